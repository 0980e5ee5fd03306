"""The Session in a process of its own, for a GUI that shares the machine.

Measured with the GUI redrawing at 60 Hz in the same process, the loop's lateness p99 was
1.3-2.8 ms: pyqtgraph paints in Python and in long C++ calls that hold the GIL, and the loop
cannot wake until they end. In its own process the loop has its own GIL. The parent keeps a
local telemetry ring (``read_since`` works the same) that a receiver thread fills from the
child's batches; control calls go down a pipe. A link is named (``switch_link``), not passed,
since links hold buses and threads that live in the child.

Children come from a fork server (``multiprocessing``'s ``forkserver``: a clean process of
its own, started from nothing, no Qt, no threads) that has imported this module once: a
child forked from it has the imports done and is up in ~0.4 s instead of ~1.5 s for a fresh
interpreter. ``prestart()`` starts the server early (the GUI does, before Qt), so that it
has finished importing by the time the window asks for its loop.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing as mp
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from hstv_hil.canbus.bus import BusConfig
from hstv_hil.closedloop import DriverControls, check_controls
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.realtime.clock import LatenessStats
from hstv_hil.realtime.links import open_link
from hstv_hil.realtime.session import LoopStats, Session, SessionEvent
from hstv_hil.realtime.telemetry import TelemetryBatch, TelemetryRing
from hstv_hil.scenarios.timetable import DriverTimeline

BATCH_PERIOD_S = 0.015  # the child sends telemetry ~65 times a second


@dataclass(frozen=True)
class SessionSpec:
    """Everything the child needs to build the Session (all picklable)."""

    vehicle: VehicleParams
    config: ControllerConfig
    calibration: Calibration
    link_kind: str = "in-process"
    bus: BusConfig | None = None
    realtime: bool = True
    initial: InitialState = field(default_factory=InitialState)
    script: DriverTimeline | None = None


def _controller(spec: SessionSpec, law: str | SteeringLaw) -> Controller:
    return Controller(spec.config.with_law(law), spec.calibration)


def _child(spec: SessionSpec, conn: Connection) -> None:
    """The child process: a Session, commands in, telemetry, stats and events out."""
    events: list[SessionEvent] = []  # the child's own (command errors)
    link = open_link(spec.link_kind, _controller(spec, spec.config.law.name), bus=spec.bus)
    session = Session(
        spec.vehicle,
        link.source,
        realtime=spec.realtime,
        initial=spec.initial,
        script=spec.script,
    )
    old_links = []
    seq = 0
    try:
        while True:
            if conn.poll(BATCH_PERIOD_S):
                op, payload = conn.recv()
                if op == "stop":
                    break
                try:
                    if op == "switch_link":
                        kind, law = payload
                        new = open_link(kind, _controller(spec, law), bus=spec.bus)
                        session.switch_controller(new.source)
                        old_links.append(link)
                        link = new
                    else:
                        getattr(session, op)(*payload)
                except Exception as exc:  # reported; the loop goes on
                    events.append(SessionEvent("error", 0.0, f"{op}: {type(exc).__name__}: {exc}"))
            batch = session.read_since(seq)
            seq = batch.last_seq
            snapshot = (session.stats(last=100), session.running, session.paused, session.recording)
            stats = link.stats()
            events.extend(session.drain_events())  # a thread-safe deque: nothing lost
            conn.send(("tick", (batch.rows, batch.last_seq, snapshot, stats, events[:])))
            events.clear()
            while len(old_links) > 0 and session.controller is link.source:
                old_links.pop(0).close()
    finally:
        session.stop()
        link.close()
        for old in old_links:
            old.close()
        conn.send(("closed", session.stats()))  # the whole run's statistics


def _context() -> mp.context.ForkServerContext:
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])
    return ctx


def prestart() -> None:
    """Start the fork server now (it imports this module's world: ~1 s, in the
    background of whatever the caller does next)."""
    from multiprocessing import forkserver

    _context()
    forkserver.ensure_running()


class ProcessSession:
    """The Session's API, with the loop in a child process (see the module docstring)."""

    def __init__(self, spec: SessionSpec, capacity_ticks: int = 1 << 16) -> None:
        self.spec = spec
        self.realtime = spec.realtime
        self.vehicle = spec.vehicle
        self._ring = TelemetryRing(capacity_ticks)
        self._driver = DriverControls(gear=spec.initial.gear)
        self._gears = set(spec.vehicle.gear_names())
        self._listeners: list[Callable[[SessionEvent], None]] = []
        self._events: list[SessionEvent] = []
        self._stats = LoopStats(LatenessStats(0, 0, 0, 0, 0, 0, 0), 0, 0, 0, "-", "-", 0)
        self._flags = (False, False, False)  # running, paused, recording
        self.link_kind = spec.link_kind
        self.link_stats: dict[str, dict[str, float | int]] = {}
        ctx = _context()
        self._conn, child_conn = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(spec, child_conn), daemon=True)
        self._proc.start()
        self._lock = threading.Lock()
        self._finished = threading.Event()
        self._ready = threading.Event()  # the child has built its Session and reports
        self.final_stats: LoopStats | None = None  # the whole run's, once stopped
        self._death: str | None = None  # why the child went, if it died
        self._receiver = threading.Thread(target=self._receive, name="hstv-rx", daemon=True)
        self._receiver.start()

    def _send(self, op: str, *payload: Any) -> None:
        # a child that has gone says why in its last events
        with self._lock, contextlib.suppress(BrokenPipeError, EOFError, OSError):
            if self._proc.is_alive():
                self._conn.send((op, payload))

    def _receive(self) -> None:
        while True:
            try:
                kind, payload = self._conn.recv()
            except (EOFError, OSError):  # the child died without closing: say so
                self._died()
                return
            if kind == "closed":  # the child's loop is over: nothing runs any more
                self.final_stats = payload
                self._flags = (False, False, False)
                self._finished.set()
                return
            self._ready.set()
            rows, _last, (stats, running, paused, recording), link_stats, events = payload
            for row in rows:
                self._ring.write(row)
            self._stats, self._flags, self.link_stats = (
                stats,
                (running, paused, recording),
                link_stats,
            )
            for e in events:
                if e.kind == "error":
                    self._death = e.message
                if e.kind in ("finished", "error"):
                    self._finished.set()
                self._events.append(e)
                for listener in self._listeners:
                    listener(e)

    def _died(self) -> None:
        self._proc.join(1)
        if self.final_stats is None and not self._finished.is_set():
            self._death = f"the loop's process died (exit code {self._proc.exitcode})"
            event = SessionEvent("error", float("nan"), self._death)
            self._events.append(event)
            for listener in self._listeners:
                listener(event)
        self._flags = (False, False, False)
        self._finished.set()

    @property
    def died(self) -> str | None:
        """Why the loop is gone, when it went without being stopped or ending its script."""
        return self._death

    # ---- the Session's API ----
    def start(self) -> None:
        self._send("start")

    def stop(self) -> None:
        if not self._proc.is_alive():
            return
        self._send("stop")
        self._proc.join(15)
        if self._proc.is_alive():
            self._proc.kill()
        self._receiver.join(5)

    def pause(self) -> None:
        self._send("pause")

    def resume(self) -> None:
        self._send("resume")

    def reset(self, initial: InitialState | None = None) -> None:
        self._send("reset", initial or self.spec.initial)

    def switch_link(self, kind: str, law: str | SteeringLaw) -> None:
        self.link_kind = kind
        self._send("switch_link", kind, law)

    def start_recording(self, paths: Sequence[Path], metadata: dict[str, str]) -> None:
        self._send("start_recording", list(paths), metadata)

    def stop_recording(self) -> None:
        self._send("stop_recording")

    def set_driver(self, controls: DriverControls | None = None, **changes: Any) -> None:
        new = controls or dataclasses.replace(self._driver, **changes)
        check_controls(new, self._gears)
        self._driver = new
        self._send("set_driver", new)

    @property
    def driver(self) -> DriverControls:
        return self._driver

    def read_since(self, seq: int, limit: int | None = None) -> TelemetryBatch:
        return self._ring.read_since(seq, limit)

    @property
    def seq(self) -> int:
        return self._ring.seq

    def stats(self, last: int | None = None) -> LoopStats:
        """The child's statistics over its last 100 ticks while running; the whole run's
        once stopped."""
        return self.final_stats or self._stats

    @property
    def running(self) -> bool:
        return self._flags[0]

    @property
    def ready(self) -> bool:
        """The child is up (imports, the Session built): start() runs at once. A start()
        sent before waits in the pipe and runs as soon as it is."""
        return self._ready.is_set()

    @property
    def paused(self) -> bool:
        return self._flags[1]

    @property
    def recording(self) -> bool:
        return self._flags[2]

    def add_listener(self, listener: Callable[[SessionEvent], None]) -> None:
        self._listeners.append(listener)

    def drain_events(self) -> list[SessionEvent]:
        out, self._events = self._events, []
        return out

    def wait_finished(self, timeout: float | None = None) -> bool:
        """Until the child's loop ends (script done or error)."""
        return self._finished.wait(timeout)
