"""XCP beside a run (``run`` / ``hil ... --xcp-a2l F --xcp-measure NAMES [--xcp-set
NAME=V@T]``): DAQ on the ECU's step event from before the first sensor set to the end; each
write just before the set of the tick at its simulated time (an event of the run); both into
the run's MF4 on its time base: a sample's time is that of the simulator's tick whose set
the ECU stepped on (the echoed 4-bit set counter, ``xcp.record.ticks_from_counter``)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hstv_hil.canbus.bus import BusConfig, open_bus
from hstv_hil.config import ConfigError
from hstv_hil.signals import Command, CommandSource, Measurements
from hstv_hil.xcp.a2l import read
from hstv_hil.xcp.master import DaqSamples, XcpMaster
from hstv_hil.xcp.record import TICK_S, Write, samples_times, write_mf4


class _WritingSource:
    """A command source with the run's writes before the ticks they are due at; anything
    else (its link state, diagnostics) is the wrapped source's."""

    def __init__(self, source: CommandSource, run: XcpRun) -> None:
        self._source, self._run = source, run

    def reset(self) -> None:
        self._source.reset()

    def step(self, m: Measurements, t: float) -> Command:
        self._run.due(t)
        return self._source.step(m, t)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)


def parse_write(text: str) -> Write:
    """NAME=V[,V...]@T (T: simulated seconds)."""
    assignment, sep, at = text.rpartition("@")
    name, eq, value = assignment.partition("=")
    try:
        values = tuple(float(v) for v in value.split(","))
        t_s = float(at)
    except ValueError:
        values, t_s = (), -1.0
    if not sep or not eq or not name or not values or t_s < 0:
        raise ConfigError(f"--xcp-set {text!r}: give NAME=VALUE@T (T in simulated seconds)")
    return Write(t_s, name.strip(), values)


@dataclass
class XcpRun:
    a2l: Path
    bus: BusConfig
    names: Sequence[str]
    writes: Sequence[Write] = ()
    emit: Callable[[str, str], None] = lambda kind, message: None
    restore: bool = False  # write the values back at the end (an ECU that outlives the run)
    samples: DaqSamples = field(init=False)
    done_writes: list[Write] = field(default_factory=list)

    def start(self) -> None:
        """Connect, do the writes due at 0 s, start DAQ (a refused connect is the caller's
        one-line error)."""
        self.description = read(self.a2l)
        for w in self.writes:
            self.description.find(w.name)  # a misspelt name fails before the run
        self.master = XcpMaster(self.description, open_bus(self.bus))
        self._pending = sorted(self.writes, key=lambda w: w.t_s)
        try:
            self.master.connect()
            self._originals = {w.name: self.master.read(w.name) for w in self.writes}
            while self._pending and self._pending[0].t_s <= 0.0:
                self._write(self._pending.pop(0), 0.0)
            sampled = self.master.start_daq(self.names)
        except ConfigError:
            self.master.close()
            raise
        self.samples = DaqSamples(sampled)
        self._stop = threading.Event()

    def _write(self, w: Write, now: float) -> None:
        self.master.write(w.name, w.values)
        done = Write(now, w.name, w.values)
        self.done_writes.append(done)
        self.emit("xcp", f"wrote {done.text()} at t = {now:.2f} s")

    def wrap(self, source: CommandSource) -> CommandSource:
        """The run's command source, doing each write just before the set of the first tick
        at or past its time (exact in simulated time, lock-step or real-time)."""
        return _WritingSource(source, self)

    def due(self, t_s: float) -> None:
        while self._pending and self._pending[0].t_s <= t_s + 1e-9:
            try:
                self._write(self._pending.pop(0), t_s)
            except ConfigError as exc:
                self.emit("error", str(exc))

    def follow(self) -> None:
        """On a thread: the samples drained as they come (a long run's memory stays small)."""
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(0.2):
            self._drain()

    def _drain(self) -> None:
        self.samples.extend(self.master.samples())

    def finish(self, records: Sequence[Path]) -> dict[str, object]:
        """Stop, close, and put DAQ and writes into each .mf4 of the run."""
        self._stop.set()
        if hasattr(self, "_thread"):
            self._thread.join()
        try:
            self.master.stop_daq()
        except ConfigError as exc:
            self.emit("error", str(exc))
        self._drain()
        if self.restore:
            for name, values in self._originals.items():
                self.master.write(name, values)
        self.master.close()
        s = self.samples
        t_s = samples_times(s, by_counter=True)
        for path in records:
            if path.suffix.lower() == ".mf4":
                write_mf4(path, self.description, s, t_s, self.done_writes, append=True)
        return {
            "signals": s.names,
            "samples": len(s.rows),
            "lost": s.lost,
            "duplicated": s.duplicated,
            "writes": [{"t_s": round(w.t_s, 2), "write": w.text()} for w in self.done_writes],
            "first_sample_t_s": round(float(t_s[0]), 2) if len(t_s) else None,
            "period_s": TICK_S,
        }
