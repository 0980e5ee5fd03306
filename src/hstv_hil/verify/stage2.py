"""Paper stage 2: the controller behind the CAN bus (the software ECU on its own thread,
frames only) against the same controller called in-process.

Error as in stage 1: max_t |a(t) - r(t)| / max_t |r(t)| on the 10 ms tick grid, r = the
in-process lock-step run. Lock-step over CAN differs only by the DBC's quantisation; the
free-running real-time run adds the bus's timing (the command of a tick's sensors arrives
during that tick and is applied from the next one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hstv_hil.closedloop import run_scenario
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.state import S
from hstv_hil.realtime.links import open_link
from hstv_hil.realtime.session import Session
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, Scenario
from hstv_hil.signals import Fault

FloatArray = npt.NDArray[np.float64]


def relative_error(a: FloatArray, ref: FloatArray) -> float:
    """The paper's stage-2 figure: max |a - ref| / max |ref| (vx and vy of an S-manoeuvre,
    signals that span their range; stage 1 normalises by the range with a floor instead)."""
    scale = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(a - ref)) / scale) if scale > 0.0 else float(np.max(np.abs(a)))


@dataclass(frozen=True)
class Stage2Result:
    scenario: str
    t_s: FloatArray
    reference: dict[str, FloatArray]  # in-process, lock-step: vx, vy
    lockstep: dict[str, FloatArray]  # software ECU over the virtual bus, lock-step
    free: dict[str, FloatArray]  # the same, free-running on the wall clock
    link_stats: dict[str, dict[str, dict[str, float | int | None]]]
    free_loop: dict[str, float | int]  # the free-running loop's timing and the ECU's safe mode

    def errors(self) -> dict[str, float]:
        out = {}
        for name in ("vx", "vy"):
            out[f"{name}_rel_err"] = relative_error(self.lockstep[name], self.reference[name])
            out[f"{name}_rel_err_free"] = relative_error(self.free[name], self.reference[name])
        return out


def run_stage2(
    vehicle: VehicleParams,
    config: ControllerConfig,
    cal: Calibration,
    scenario: Scenario,
    progress: Callable[[str], None] | None = None,
) -> Stage2Result:
    say = progress or (lambda _text: None)
    say("in-process reference (lock-step)")
    ref = run_scenario(vehicle, Controller(config, cal), scenario).trajectory.states[1:]
    say("software ECU over the virtual bus, lock-step")
    link = open_link("virtual-ecu", Controller(config, cal), lockstep=True)
    try:
        lock = run_scenario(vehicle, link.source, scenario).trajectory.states[1:]
        stats = {"lockstep": link.stats()}
    finally:
        link.close()
    say(f"software ECU over the virtual bus, free-running, {scenario.duration_s:g} s real time")
    link = open_link("virtual-ecu", Controller(config, cal), lockstep=False)
    try:
        session = Session(
            vehicle,
            link.source,
            realtime=True,
            initial=scenario.initial_state(vehicle),
            script=scenario.driver_timeline(vehicle),
        )
        with session:
            session.wait_finished(scenario.duration_s + 60.0)
        rows = session.read_since(0).rows
        stats["free"] = link.stats()
        lat = session.stats().lateness
        safe_ticks = int(np.count_nonzero(rows[:, COLUMN["fault"]] == Fault.SENSOR_FRAMES_TIMEOUT))
        free_loop: dict[str, float | int] = {
            "lateness_us_max": lat.lateness_us_max,
            "overruns": lat.overruns,
            "ecu_safe_mode_ticks": safe_ticks,
        }
    finally:
        link.close()
    n = ref.shape[0]
    if rows.shape[0] != n:
        raise RuntimeError(f"free-running run has {rows.shape[0]} ticks, expected {n}")
    return Stage2Result(
        scenario=scenario.name,
        t_s=np.arange(1, n + 1, dtype=np.float64) * CONTROL_TICK_S,
        reference={"vx": ref[:, S.VX], "vy": ref[:, S.VY]},
        lockstep={"vx": lock[:, S.VX], "vy": lock[:, S.VY]},
        free={"vx": rows[:, COLUMN["vx_m_s"]], "vy": rows[:, COLUMN["vy_m_s"]]},
        link_stats=stats,
        free_loop=free_loop,
    )


def plot_stage2(result: Stage2Result, path: Path) -> None:
    """Like the paper's Figs. 12-13: v_x and v_y in-process vs through the ECU, and the error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = result.t_s
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for col, (name, unit) in enumerate((("vx", "v_x, m/s"), ("vy", "v_y, m/s"))):
        ref = result.reference[name]
        ax = axes[0, col]
        ax.plot(t, ref, "k", lw=2.0, label="in-process (virtual environment)")
        ax.plot(t, result.lockstep[name], "--", label="ECU over CAN, lock-step")
        ax.plot(t, result.free[name], ":", label="ECU over CAN, free-running")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        scale = float(np.max(np.abs(ref)))
        err = axes[1, col]
        err.plot(t, 100 * (result.lockstep[name] - ref) / scale, label="lock-step")
        err.plot(t, 100 * (result.free[name] - ref) / scale, label="free-running")
        err.set_ylabel(f"error in {name}, % of max |{name}|")
        err.set_xlabel("t, s")
        err.grid(alpha=0.3)
        err.legend(fontsize=8)
    fig.suptitle(f"Stage 2: {result.scenario}, controller in-process vs behind the CAN bus")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
