"""Session: the one API the CLI and the GUI drive the simulator through.

A Session owns a plant, a controller link and a loop thread. The loop runs 10 ms ticks, paced
on the wall clock (``realtime=True``) or back to back as fast as the CPU allows (lock-step,
deterministic). The numba step releases the GIL, so other threads (GUI, recorder) run while it
computes. Driver input goes in through ``set_driver`` (any thread); telemetry comes out
through ``read_since`` (copies from a preallocated ring); events (faults, mode changes,
errors, the end of a script) through ``on_event`` callbacks, called on the loop thread (keep
them short; a GUI should hand them to its own thread), and ``drain_events``.

Controller links: ``in-process`` (the controller called directly). The CAN link (a software
ECU or a real one behind an adapter) plugs in at the same place (``CommandSource``).
"""

from __future__ import annotations

import collections
import dataclasses
import gc
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from hstv_hil.closedloop import ClosedLoop, DriverControls, check_controls, driver_at
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState, Plant, actual_curvature, theoretical_curvature
from hstv_hil.model.state import A, S
from hstv_hil.realtime.clock import (
    LatenessStats,
    Pacer,
    PacingConfig,
    try_realtime_priority,
    try_timer_slack,
)
from hstv_hil.realtime.recording import RecordingThread
from hstv_hil.realtime.telemetry import (
    CHANNELS,
    COLUMN,
    N_COLUMNS,
    TelemetryBatch,
    TelemetryRing,
    gear_code,
)
from hstv_hil.record import open_writer
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, DriverTimeline
from hstv_hil.signals import IN_PROCESS_LINK, Command, CommandSource, Fault, Mode


@dataclass(frozen=True)
class SessionEvent:
    # 'mode', 'fault', 'reset', 'finished', 'error', 'recording', 'engine', 'plant', 'link'
    kind: str
    t_s: float
    message: str


@dataclass(frozen=True)
class LoopStats:
    lateness: LatenessStats
    tick_us_median: float
    tick_us_p99: float
    ticks: int
    sched_fifo: str
    timer_slack: str
    recording_lost_ticks: int


_TICK_SAMPLES = 1 << 16
_FROM_STATE = {
    "vx_m_s": S.VX,
    "vy_m_s": S.VY,
    "yaw_rate_rad_s": S.WZ,
    "x_m": S.X,
    "y_m": S.Y,
    "heading_rad": S.THETA,
    "engine_rad_s": S.W_ICE,
    "motor_rad_s": S.W_M,
    "pressure_pr_pa": S.P_PR,
    "pressure_ret_pa": S.P_RET,
    "swashplate": S.E_P,
}
_FROM_AUX = {
    "ax_m_s2": A.AX,
    "ay_m_s2": A.AY,
    "drive_wheel_left_rad_s": A.W_DW_L,
    "drive_wheel_right_rad_s": A.W_DW_R,
}
_STATE_COLUMNS = np.array([COLUMN[n] for n in _FROM_STATE])
_STATE_INDEX = np.array(list(_FROM_STATE.values()))
_AUX_COLUMNS = np.array([COLUMN[n] for n in _FROM_AUX])
_AUX_INDEX = np.array(list(_FROM_AUX.values()))


class Session:
    def __init__(
        self,
        vehicle: VehicleParams,
        controller: CommandSource,
        *,
        realtime: bool = True,
        pacing: PacingConfig | None = None,
        initial: InitialState | None = None,
        script: DriverTimeline | None = None,
        gyro: bool = True,
        capacity_ticks: int = 1 << 16,
        record: Sequence[Path] = (),
        metadata: dict[str, str] | None = None,
        on_event: Callable[[SessionEvent], None] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.realtime = realtime
        self.pacing = pacing or PacingConfig()
        self._loop = ClosedLoop(vehicle, controller, gyro=gyro)
        self._initial = initial or InitialState()
        self._script = script
        self._gears = set(vehicle.gear_names())
        self._driver = DriverControls(gear=self._initial.gear)
        self._driver_lock = threading.Lock()
        self._ring = TelemetryRing(capacity_ticks)
        self._pacer = Pacer(self.pacing)
        self._tick_ns = np.zeros(_TICK_SAMPLES, dtype=np.int64)
        self._listeners = [on_event] if on_event is not None else []
        self._events: collections.deque[SessionEvent] = collections.deque(maxlen=1000)
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._finished = threading.Event()
        self._death: str | None = None  # why the loop stopped, if an error stopped it
        self._reset_request: list[InitialState] = []
        self._switch_request: list[CommandSource] = []
        self._thread: threading.Thread | None = None
        self._sched, self._slack = "off (not started)", "off (not started)"
        self._recorder: RecordingThread | None = None
        self._lost_ticks = 0
        if record:
            self.start_recording(record, metadata or {})
        self._ticks = 0
        self._loop.reset(self._initial)
        # The first call of each numba kernel in a process costs milliseconds (dispatch,
        # cache load): pay it here on a scratch plant, not in the first paced tick.
        Plant(vehicle, CONTROL_TICK_S).advance()

    # ---- control (any thread) ----
    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("the session has already been started")
        # A full collection of this process's ~120 000 objects takes ~30 ms: a stall of three
        # ticks whenever it comes. Freezing what exists now leaves later collections only the
        # few objects the loop creates.
        gc.collect()
        gc.freeze()
        self._saved_switch = sys.getswitchinterval()
        if self.realtime:
            sys.setswitchinterval(self.pacing.gil_switch_interval_s)
        if self._recorder is not None:
            self._recorder.start()
        self._thread = threading.Thread(target=self._run, name="hstv-loop", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop and close the recordings (safe to call twice)."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join()
        self.stop_recording()
        if self._thread is not None:
            sys.setswitchinterval(self._saved_switch)

    @property
    def died(self) -> str | None:
        """Why the loop stopped, when an error stopped it."""
        return self._death

    def pause(self) -> None:
        self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def ready(self) -> bool:
        """Whether start() would run at once (in this process: always)."""
        return True

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def reset(self, initial: InitialState | None = None) -> None:
        """Restart the vehicle and the controller at the next tick (t = 0 again)."""
        self._reset_request.append(initial or self._initial)

    def switch_controller(self, controller: CommandSource) -> None:
        """Close the loop through another controller link from the next tick on, without
        stopping the vehicle (the new link starts from its reset state)."""
        self._switch_request.append(controller)

    @property
    def controller(self) -> CommandSource:
        return self._loop.controller

    def start_recording(self, paths: Sequence[Path], metadata: dict[str, str]) -> None:
        """Record from now on (a running session too); replaces a recording in progress."""
        self.stop_recording()
        writers = [open_writer(p, CHANNELS, metadata) for p in paths]
        self._recorder = RecordingThread(self._ring, writers, on_loss=self._lost)
        if self._thread is not None:
            self._recorder.start()

    def stop_recording(self) -> None:
        if self._recorder is not None:
            self._recorder.finish()
            self._recorder = None

    @property
    def recording(self) -> bool:
        return self._recorder is not None

    def set_driver(self, controls: DriverControls | None = None, **changes: Any) -> None:
        """Replace the driver's controls, or change some of them (``steering_angle_deg=...``)."""
        with self._driver_lock:
            new = controls or dataclasses.replace(self._driver, **changes)
            check_controls(new, self._gears)
            self._driver = new

    @property
    def driver(self) -> DriverControls:
        return self._driver

    def wait_finished(self, timeout: float | None = None) -> bool:
        """Block until the loop ends (script done, error, stop); True if it has."""
        return self._finished.wait(timeout)

    def __enter__(self) -> Session:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # ---- outputs (any thread) ----
    def read_since(self, seq: int, limit: int | None = None) -> TelemetryBatch:
        return self._ring.read_since(seq, limit)

    @property
    def seq(self) -> int:
        return self._ring.seq

    def add_listener(self, listener: Callable[[SessionEvent], None]) -> None:
        self._listeners.append(listener)

    def drain_events(self) -> list[SessionEvent]:
        out = []
        while self._events:
            out.append(self._events.popleft())
        return out

    def stats(self, last: int | None = None) -> LoopStats:
        """Loop statistics over the whole run, or the percentiles over the ``last`` ticks
        (cheap enough for a progress line or a status bar)."""
        n = min(self._ticks, _TICK_SAMPLES, last or _TICK_SAMPLES)
        idx = np.arange(self._ticks - n, self._ticks) % _TICK_SAMPLES
        ticks_us = self._tick_ns[idx] / 1000.0 if n else np.zeros(1)
        med, p99 = np.percentile(ticks_us, [50, 99])
        return LoopStats(
            lateness=self._pacer.stats(last),
            tick_us_median=round(float(med), 1),
            tick_us_p99=round(float(p99), 1),
            ticks=self._ticks,
            sched_fifo=self._sched,
            timer_slack=self._slack,
            recording_lost_ticks=self._lost_ticks,
        )

    # ---- the loop thread ----
    def emit(self, kind: str, message: str) -> None:
        """Report an event (also used by a controller link for its own events)."""
        event = SessionEvent(kind, self._loop.t_s, message)
        self._events.append(event)
        for listener in self._listeners:
            listener(event)

    def _lost(self, n: int) -> None:
        self._lost_ticks += n
        self.emit("recording", f"{n} ticks overwritten before the recorder got them")

    def _run(self) -> None:
        try:
            if self.realtime:
                self._sched = try_realtime_priority(self.pacing.realtime_priority)
                self._slack = try_timer_slack()
                self._pacer.start()
            else:
                self._sched = self._slack = "off (lock-step)"
            self._loop_body()
        except Exception as exc:  # reported, never silent: the loop must not die unseen
            self._death = f"loop stopped: {type(exc).__name__}: {exc}"
            self.emit("error", self._death)
        finally:
            self._finished.set()

    def _loop_body(self) -> None:
        row = np.zeros(N_COLUMNS)
        mode, fault = Mode.STRAIGHT, Fault.NONE
        engine_running = True
        tick = 0
        while not self._stop.is_set():
            lateness_ns = self._pacer.wait() if self.realtime else 0
            if self._switch_request:
                self._loop.controller = self._switch_request.pop(0)
                self._loop.controller.reset()
                self.emit("link", "controller link switched")
            if self._reset_request:
                initial = self._reset_request.pop(0)
                self._loop.reset(initial)
                tick = 0
                self.emit("reset", "vehicle and controller reset")
            if self._paused.is_set():
                if not self.realtime:
                    time.sleep(0.001)
                continue
            driver = self._driver
            if self._script is not None:
                if tick >= self._script.t_s.shape[0]:
                    self.emit("finished", "the scenario's script has ended")
                    return
                driver = driver_at(self._script, tick)
            t0 = time.perf_counter_ns()
            t_s = self._loop.t_s
            _, command = self._loop.tick(driver)
            self._fill(row, t_s, tick, self._loop.applied, command)
            tick_ns = time.perf_counter_ns() - t0
            row[COLUMN["lateness_us"]] = lateness_ns / 1000.0
            row[COLUMN["tick_us"]] = tick_ns / 1000.0
            self._ring.write(row)
            self._tick_ns[self._ticks % _TICK_SAMPLES] = tick_ns
            self._ticks += 1
            tick += 1
            if command.mode is not mode:
                mode = command.mode
                self.emit("mode", mode.label)
            if command.fault is not fault:
                fault = command.fault
                if fault is not Fault.NONE:
                    self.emit("fault", fault.label)
            plant = self._loop.plant
            if plant.engine_running != engine_running:
                engine_running = plant.engine_running
                self.emit(
                    "engine",
                    "engine running again"
                    if engine_running
                    else "engine stalled (the starter, E in the window, restarts it)",
                )
            if plant.cap_hit_last_tick:
                self.emit("plant", "integrator sub-step cap hit: this tick is less accurate")
            if not math.isfinite(row[COLUMN["vx_m_s"]]):
                self.emit("error", "the simulation produced non-finite values; stopped")
                return

    def _fill(
        self, row: np.ndarray, t_s: float, tick: int, d: DriverControls, cmd: Command
    ) -> None:
        """One telemetry row: the state after the tick, the inputs and command of the tick."""
        plant = self._loop.plant
        x, aux = plant.state, plant.aux
        diag = getattr(self._loop.controller, "diagnostics", None)
        c = COLUMN
        row[c["t_s"]] = t_s + CONTROL_TICK_S
        row[c["seq"]] = self._ring.seq + 1
        row[c["tick"]] = tick
        row[_STATE_COLUMNS] = x[_STATE_INDEX]
        row[_AUX_COLUMNS] = aux[_AUX_INDEX]
        vx, vy, wz = x[S.VX], x[S.VY], x[S.WZ]
        row[c["speed_m_s"]] = math.hypot(vx, vy)
        row[c["curvature_actual_1_m"]] = actual_curvature(
            vx, vy, wz, self.vehicle.smoothing.speed_m_s
        )
        row[c["curvature_theoretical_1_m"]] = theoretical_curvature(
            aux[A.W_DW_L], aux[A.W_DW_R], 0.5 * self.vehicle.body.track_gauge_m
        )
        row[c["steering_angle_deg"]] = d.steering_angle_deg
        row[c["accelerator"]] = d.accelerator
        row[c["brake"]] = d.brake
        row[c["gear"]] = gear_code(d.gear)
        row[c["turn_in_place"]] = d.turn_in_place
        row[c["pump_h_cmd"]] = cmd.pump_h
        row[c["gearbox_brake_cmd"]] = cmd.gearbox_brake
        row[c["mode"]] = cmd.mode
        row[c["fault"]] = cmd.fault
        row[c["curvature_req_1_m"]] = cmd.curvature_req_1_m
        link = getattr(self._loop.controller, "link_state", IN_PROCESS_LINK)
        row[c["link_ok"]] = link.ok
        row[c["command_age_ticks"]] = link.age_ticks
        row[c["command_source"]] = link.origin
        nan = math.nan
        row[c["curvature_est_1_m"]] = diag.curvature_est_1_m if diag else nan
        row[c["correction"]] = diag.correction if diag else nan
        row[c["dw_req_rad_s"]] = diag.dw_req_rad_s if diag else nan
        row[c["dw_meas_rad_s"]] = diag.dw_meas_rad_s if diag else nan
