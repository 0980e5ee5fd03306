"""Paper stage 1: the real-time model (dt = 0.01 s) against a half step and a tight reference.

Error of a signal a against a reference r, both on the 10 ms tick grid:
    max_t |a(t) - r(t)| / max_t |r(t)|
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import initial_state_vector, simulate
from hstv_hil.model.reference import reference_states
from hstv_hil.model.state import S
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, Scenario, step_inputs

FloatArray = npt.NDArray[np.float64]
SIGNALS = (("vx", S.VX), ("vy", S.VY), ("wz", S.WZ))


def relative_error(a: FloatArray, ref: FloatArray) -> float:
    scale = float(np.max(np.abs(ref)))
    if scale == 0.0:
        return float(np.max(np.abs(a)))
    return float(np.max(np.abs(a - ref)) / scale)


@dataclass(frozen=True)
class Stage1Result:
    scenario: str
    t_s: FloatArray
    real_time: FloatArray  # states at dt = 0.01 s on the tick grid
    half_step: FloatArray  # dt = 0.005 s
    reference: FloatArray  # Radau
    reference_rtol: float
    wall_s: dict[str, float]

    def errors(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for name, s in SIGNALS:
            out[f"{name}_rel_err"] = relative_error(self.real_time[:, s], self.reference[:, s])
        for name, s in SIGNALS:
            out[f"{name}_rel_err_vs_half_step"] = relative_error(
                self.real_time[:, s], self.half_step[:, s]
            )
        for name, s in SIGNALS:
            out[f"{name}_rel_err_half_step_vs_reference"] = relative_error(
                self.half_step[:, s], self.reference[:, s]
            )
        return out


def run_stage1(
    params: VehicleParams,
    scenario: Scenario,
    rtol: float = 1e-8,
    progress: Callable[[int, int], None] | None = None,
) -> Stage1Result:
    ticks = scenario.tick_inputs(params)
    x0 = initial_state_vector(params, scenario.initial_state())
    wall: dict[str, float] = {}
    runs: dict[str, FloatArray] = {}
    for label, dt in (("real_time", CONTROL_TICK_S), ("half_step", CONTROL_TICK_S / 2)):
        t0 = time.perf_counter()
        traj = simulate(params, x0, step_inputs(ticks, dt), dt)
        wall[label] = time.perf_counter() - t0
        stride = round(CONTROL_TICK_S / dt)
        runs[label] = traj.states[::stride]
    t0 = time.perf_counter()
    ref = reference_states(params, x0, ticks, CONTROL_TICK_S, rtol=rtol, progress=progress)
    wall["reference"] = time.perf_counter() - t0
    return Stage1Result(
        scenario=scenario.name,
        t_s=np.arange(ticks.shape[0] + 1) * CONTROL_TICK_S,
        real_time=runs["real_time"],
        half_step=runs["half_step"],
        reference=ref,
        reference_rtol=rtol,
        wall_s=wall,
    )


def plot_stage1(result: Stage1Result, path: Path) -> None:
    """Longitudinal and lateral speed (the paper's Figs. 9-10) and yaw rate, with the error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True, width_ratios=(3, 2))
    labels = (
        ("vx", S.VX, "longitudinal speed v_x, m/s"),
        ("vy", S.VY, "transverse speed v_y, m/s"),
        ("wz", S.WZ, "yaw rate ω_z, rad/s"),
    )
    t = result.t_s
    for row, (_name, s, title) in enumerate(labels):
        ax = axes[row, 0]
        ax.plot(t, result.reference[:, s], "k-", lw=2.5, alpha=0.35, label="Radau reference")
        ax.plot(t, result.half_step[:, s], "b--", lw=1.2, label="dt = 0.005 s")
        ax.plot(t, result.real_time[:, s], "r-", lw=0.9, label="dt = 0.01 s (real time)")
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        err = axes[row, 1]
        scale = np.max(np.abs(result.reference[:, s])) or 1.0
        err.plot(
            t,
            100 * (result.real_time[:, s] - result.reference[:, s]) / scale,
            "r-",
            lw=0.9,
            label="0.01 s - reference",
        )
        err.plot(
            t,
            100 * (result.half_step[:, s] - result.reference[:, s]) / scale,
            "b--",
            lw=0.9,
            label="0.005 s - reference",
        )
        err.set_ylabel("error, % of max |ref|")
        err.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 1].legend(loc="best", fontsize=8)
    axes[2, 0].set_xlabel("t, s")
    axes[2, 1].set_xlabel("t, s")
    e = result.errors()
    fig.suptitle(
        f"Stage 1, {result.scenario}: real-time step against Radau "
        f"(rtol {result.reference_rtol:g}); "
        f"max error vx {100 * e['vx_rel_err']:.3f} %, vy {100 * e['vy_rel_err']:.3f} %, "
        f"wz {100 * e['wz_rel_err']:.3f} %"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
