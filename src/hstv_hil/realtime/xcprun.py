"""XCP beside a run (``run`` / ``hil ... --xcp-a2l F --xcp-measure NAMES [--xcp-set
NAME=V@T]``): DAQ on the ECU's step event from before the first sensor set to the end, the
writes at their simulated times (each an event of the run), and both into the run's MF4 on
its time base: a sample's time is that of the simulator's tick whose set the ECU stepped on
(the echoed 4-bit set counter, ``xcp.record.ticks_from_counter``)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hstv_hil.canbus.bus import BusConfig, open_bus
from hstv_hil.config import ConfigError
from hstv_hil.xcp.a2l import read
from hstv_hil.xcp.master import DaqSamples, XcpMaster
from hstv_hil.xcp.record import TICK_S, Write, samples_times, write_mf4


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
    samples: DaqSamples = field(init=False)
    done_writes: list[Write] = field(default_factory=list)

    def start(self) -> None:
        """Connect and start DAQ (a refused connect is the caller's one-line error)."""
        self.description = read(self.a2l)
        for w in self.writes:
            self.description.find(w.name)  # a misspelt name fails before the run
        self.master = XcpMaster(self.description, open_bus(self.bus))
        try:
            self.master.connect()
            sampled = self.master.start_daq(self.names)
        except ConfigError:
            self.master.close()
            raise
        self.samples = DaqSamples(sampled)
        self._stop = threading.Event()
        self._pending = sorted(self.writes, key=lambda w: w.t_s)

    def follow(self, simulated_s: Callable[[], float]) -> None:
        """On a thread: the writes when simulated time reaches them, the samples drained."""
        self._thread = threading.Thread(target=self._loop, args=(simulated_s,), daemon=True)
        self._thread.start()

    def _loop(self, simulated_s: Callable[[], float]) -> None:
        while not self._stop.wait(0.002 if self._pending else 0.2):
            now = simulated_s()
            while self._pending and now >= self._pending[0].t_s:
                w = self._pending.pop(0)
                try:
                    self.master.write(w.name, w.values)
                except ConfigError as exc:
                    self.emit("error", str(exc))
                    continue
                done = Write(now, w.name, w.values)
                self.done_writes.append(done)
                self.emit("xcp", f"wrote {done.text()} at t = {now:.2f} s")
            self._drain()

    def _drain(self) -> None:
        more = self.master.samples()
        s = self.samples
        s.events += more.events
        s.rows += more.rows
        s.lost += more.lost
        s.duplicated += more.duplicated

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
