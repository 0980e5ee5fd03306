"""Does the steering angle mean one curvature whatever the gear? (``hstv-hil verify curvature``)

For every forward gear, at a steady speed in that gear (the same accelerator, so about the same
engine speed), and for three steering angles, the vehicle is driven to a steady turn with three
controllers: the hard link (h a fixed function of alpha), the paper's law (Eqs. 12-16 + PI on
the drive-wheel speed difference), the paper's law with the curvature feedback (gyro), and the
same without a gyro (the calibration's fitted slip correction as a feed-forward). The speed
keeper holds each gear's speed, so the test means the same on any vehicle. ``--no-gyro`` runs
every law without a gyro (paper+feedback left out): the paper's law then stands on the
calibration's slip map, if it has one (``hstv-hil calibrate --fit-slip``).

How the angles are chosen: every gear must reach them. The common reach is
k_common = min over gears of min(0.6 * HSSM reach, 0.3 g / v^2): the HSSM reach is the largest
required curvature at |h| = 1 (Eq. 4 with Eq. 13's L/B, from the calibration) with 40 % left
for the PI, the slip correction and the gear-change transients; v is the gear's speed at the
nominal engine speed. The k_req are 0.3, 0.6 and 0.9 x k_common, and the angles those the
paper's law maps to them.

Steady state: the last second of a 20 s run (steering ramped in from 0.5 s to 1.5 s); the run is
flagged unsteady if yaw rate or speed still change by more than 0.5 % over its last 2 s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil import parallel
from hstv_hil.closedloop import batch_controller, run_timeline
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.model.coupled import F
from hstv_hil.model.params import GRAVITY_M_S2, RPM, VehicleParams
from hstv_hil.model.plant import InitialState, actual_curvature, theoretical_curvature
from hstv_hil.model.state import A, S
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, DriverTimeline
from hstv_hil.signals import Fault, Mode

#: paper+no-gyro: the feedback enabled without a gyro, i.e. the calibration's slip correction
#: applied as a feed-forward (the curvature is not observable)
LAWS = ("hard-link", "paper", "paper+feedback", "paper+no-gyro")
#: summary key -> law: max |k_actual / k_req - 1| over its turns
SUMMARY_LAWS = {
    "cs_max_rel_dev": "paper",
    "fb_max_rel_dev": "paper+feedback",
    "no_gyro_max_rel_dev": "paper+no-gyro",
}
NOMINAL_ENGINE_RPM = 1750.0  # each gear is driven at the speed this engine speed gives
LATERAL_ACCEL_MAX_M_S2 = 0.3 * GRAVITY_M_S2
HSSM_RESERVE = 0.6
FRACTIONS = (0.3, 0.6, 0.9)
DURATION_S = 20.0
AVERAGE_S = 1.0
STEADY_WINDOW_S = 2.0
STEADY_TOL = 0.005


def _sig(v: float) -> float:
    """Seven significant digits: enough for every figure, short JSON."""
    return float(f"{v:.7g}")


@dataclass(frozen=True)
class Row:
    gear: str
    alpha_deg: float
    law: str
    speed_mps: float
    k_req: float
    k_theoretical: float
    k_actual: float
    steady: bool
    k_cmd: float  # k_req x the controller's correction (the slip map's, the feedback's)


def law_configs(base: ControllerConfig) -> dict[str, ControllerConfig]:
    paper = dataclasses.replace(
        base.with_law("linear"), feedback=dataclasses.replace(base.feedback, enabled=False)
    )
    feedback = dataclasses.replace(paper, feedback=dataclasses.replace(base.feedback, enabled=True))
    return {
        "hard-link": paper.with_law("hard-link"),
        "paper": paper,
        "paper+feedback": feedback,
        "paper+no-gyro": feedback,  # the same controller, run without a gyro
    }


def gear_speed(cal: Calibration, gear: str, engine_rpm: float = NOMINAL_ENGINE_RPM) -> float:
    """The vehicle speed in a gear at this engine speed (rolling, no slip)."""
    w_carrier = engine_rpm * RPM / cal.gear_ratios[gear]
    return 0.5 * cal.wheel_speed_sum_per_carrier * w_carrier * cal.drive_wheel_radius_m


def common_curvature(cal: Calibration, gears: tuple[str, ...]) -> float:
    reach = []
    for g in gears:
        hssm = HSSM_RESERVE * cal.max_curvature_theoretical(g) / cal.slip_ratio
        reach.append(min(hssm, LATERAL_ACCEL_MAX_M_S2 / gear_speed(cal, g) ** 2))
    return min(reach)


@dataclass(frozen=True)
class TurnCase:
    """One steady turn: the controller at a fixed steering angle, the speed keeper holding
    ``speed_m_s`` in ``gear`` (a picklable case for ``hstv_hil.parallel``)."""

    vehicle: VehicleParams
    config: ControllerConfig
    cal: Calibration
    gear: str
    alpha_deg: float
    speed_m_s: float
    gyro: bool = True
    duration_s: float = DURATION_S
    core: str = "auto"  # closedloop.batch_controller: the C core where it builds, bit-identical


@dataclass(frozen=True)
class TurnResult:
    speed_m_s: float
    k_theoretical: float
    k_actual: float
    steady: bool
    lateral_accel_max_m_s2: float
    pressure_max_pa: float
    h_final: float
    correction: float  # the controller's k_cmd / k_req at the end
    mode_ticks: dict[str, int]
    fault_ticks: int


def turn_timeline(case: TurnCase) -> DriverTimeline:
    """The driver of a steady turn: the angle ramped in from 0.5 s to 1.5 s, then held; the
    speed keeper on the case's speed in its gear."""
    n = round(case.duration_s / CONTROL_TICK_S)
    t = np.arange(n, dtype=np.float64) * CONTROL_TICK_S
    return DriverTimeline(
        t_s=t,
        accelerator=np.zeros(n),
        brake=np.zeros(n),
        steering_deg=np.clip((t - 0.5) / 1.0, 0.0, 1.0) * case.alpha_deg,
        turn_in_place=np.zeros(n, dtype=bool),
        gear=(case.gear,) * n,
        target_speed_m_s=np.full(n, case.speed_m_s),
    )


def steady_turn(case: TurnCase, check: Callable[[float], None] | None = None) -> TurnResult:
    """The end of a run at a fixed angle (:func:`turn_timeline`): the last second's mean, and
    whether yaw rate and speed had settled (module docstring). ``case.core``: which controller
    (``closedloop.batch_controller``; the C core runs in the compiled loop, several times
    faster, bit-identical); ``check``: ``closedloop.run_timeline``'s."""
    controller = batch_controller(case.config, case.cal, case.core)
    initial = InitialState(speed_m_s=case.speed_m_s, gear=case.gear)
    timeline = turn_timeline(case)
    run = run_timeline(case.vehicle, controller, timeline, initial, gyro=case.gyro, check=check)
    x, aux, cmd = run.states[1:], run.aux[1:], run.commands
    n_avg = round(AVERAGE_S / CONTROL_TICK_S)
    n_window = min(round(STEADY_WINDOW_S / CONTROL_TICK_S), x.shape[0])
    eps_v = case.vehicle.smoothing.speed_m_s
    log = np.column_stack(  # speed, yaw rate, w_left, w_right, the path's curvature
        (
            np.hypot(x[:, S.VX], x[:, S.VY]),
            x[:, S.WZ],
            aux[:, A.W_DW_L],
            aux[:, A.W_DW_R],
            actual_curvature(x[:, S.VX], x[:, S.VY], x[:, S.WZ], eps_v),
        )
    )
    last = log[-n_avg:].mean(axis=0)
    start = log[-n_window]
    steady = bool(
        abs(log[-1, 0] - start[0]) <= STEADY_TOL * abs(last[0])
        and abs(log[-1, 1] - start[1]) <= STEADY_TOL * abs(last[1])
    )
    speed, _, w_left, w_right, k_actual = (float(v) for v in last)
    half_gauge = 0.5 * case.vehicle.body.track_gauge_m
    modes = cmd[:, F.MODE].astype(int)
    return TurnResult(
        speed_m_s=speed,
        k_theoretical=float(theoretical_curvature(w_left, w_right, half_gauge)),
        k_actual=k_actual,
        steady=steady,
        lateral_accel_max_m_s2=float(np.abs(aux[:, A.AY]).max()),
        pressure_max_pa=float(np.maximum(x[:, S.P_PR], x[:, S.P_RET]).max()),
        h_final=float(cmd[-1, F.PUMP_H]),
        correction=float(cmd[-1, F.FACTOR]),
        mode_ticks={m.name.lower(): int(np.count_nonzero(modes == m)) for m in Mode},
        fault_ticks=int(np.count_nonzero(cmd[:, F.FAULT] != Fault.NONE)),
    )


def run_turns(
    cases: list[TurnCase],
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[TurnResult]:
    """Steady turns on the sweep executor (serial for one worker), in the cases' order."""
    return parallel.results(steady_turn, cases, workers, progress, lambda i: f"steady turn {i}")


@dataclass(frozen=True)
class CurvatureResult:
    rows: tuple[Row, ...]
    k_common: float
    slip_ratio: float  # L/B
    gyro: bool = True  # False: every law ran without one

    def _of(self, law: str) -> list[Row]:
        return [r for r in self.rows if r.law == law]

    def summary(self) -> dict[str, float]:
        """The figures of the laws that ran (``run_curvature`` may run fewer)."""
        lb = self.slip_ratio
        out = {}
        for key, law in SUMMARY_LAWS.items():
            rows = self._of(law)
            if rows:
                out[key] = max(abs(r.k_actual - r.k_req) / r.k_req for r in rows)
        if paper := self._of("paper"):
            # Eq. 1 on the wheel speeds against Eq. 13's model of what was commanded: the
            # inner loop's accuracy (the slip map's correction is in k_cmd)
            out["cs_max_rel_dev_theoretical"] = max(
                abs(r.k_theoretical - lb * r.k_cmd) / (lb * r.k_cmd) for r in paper
            )
        if hard := self._of("hard-link"):
            spreads = []
            for alpha in sorted({r.alpha_deg for r in hard}):
                ks = [r.k_actual for r in hard if r.alpha_deg == alpha]
                spreads.append(max(ks) / min(ks))
            out["hard_link_spread"] = min(spreads)
        return out

    def to_json(self) -> dict[str, Any]:
        rows = [
            {k: (_sig(v) if isinstance(v, float) else v) for k, v in dataclasses.asdict(r).items()}
            for r in self.rows
        ]
        return {
            "rows": rows,
            **{k: _sig(v) for k, v in self.summary().items()},
            "k_common_1_m": _sig(self.k_common),
            "angle_choice": (
                f"k_req = {', '.join(str(f) for f in FRACTIONS)} x k_common; k_common = min over "
                f"gears of min({HSSM_RESERVE} x HSSM reach, 0.3 g / v^2)"
            ),
            "all_steady": all(r.steady for r in self.rows),
            "gyro": self.gyro,
        }


def curvature_targets(cal: Calibration, law: SteeringLaw) -> list[tuple[float, float]]:
    """(k_req, steering angle) of the three turns every gear is tested at."""
    k_common = common_curvature(cal, cal.forward_gears)
    return [(f * k_common, law.inverse(f * k_common, 0.0)) for f in FRACTIONS]


def run_curvature(
    vehicle: VehicleParams,
    base: ControllerConfig,
    cal: Calibration,
    progress: Callable[[int, int], None] | None = None,
    laws: tuple[str, ...] = LAWS,
    workers: int = 1,
    gyro: bool = True,
) -> CurvatureResult:
    """Every gear x angle x law; ``gyro=False`` runs every law without a gyro (the laws
    that need one are left out)."""
    gears = vehicle.forward_gears
    configs = law_configs(base)
    if not gyro:
        laws = tuple(law for law in laws if law != "paper+feedback")
    k_common = common_curvature(cal, gears)
    targets = curvature_targets(cal, configs["paper"].law)
    keys = [(g, k_req, alpha, law) for g in gears for k_req, alpha in targets for law in laws]
    cases = [
        TurnCase(
            vehicle,
            configs[law],
            cal,
            g,
            alpha,
            gear_speed(cal, g),
            gyro=gyro and law != "paper+no-gyro",
        )
        for g, _, alpha, law in keys
    ]
    rows = tuple(
        Row(
            g,
            alpha,
            law,
            r.speed_m_s,
            k_req,
            r.k_theoretical,
            r.k_actual,
            r.steady,
            k_req * r.correction,
        )
        for (g, k_req, alpha, law), r in zip(keys, run_turns(cases, workers, progress), strict=True)
    )
    return CurvatureResult(rows=rows, k_common=k_common, slip_ratio=cal.slip_ratio, gyro=gyro)


def plot_curvature(result: CurvatureResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    alphas = sorted({r.alpha_deg for r in result.rows})
    fig, axes = plt.subplots(1, len(alphas), figsize=(4.2 * len(alphas), 4.0), sharey=False)
    styles = {"hard-link": "s--", "paper": "o-", "paper+feedback": "^-", "paper+no-gyro": "v:"}
    for ax, alpha in zip(np.atleast_1d(axes), alphas, strict=True):
        rows = [r for r in result.rows if r.alpha_deg == alpha]
        k_req = rows[0].k_req
        for law in LAWS:
            pts = [r for r in rows if r.law == law]
            if not pts:
                continue
            ax.plot([r.gear for r in pts], [r.k_actual for r in pts], styles[law], label=law)
        ax.axhline(k_req, color="k", lw=0.8, ls=":", label="k_req")
        ax.set_title(f"alpha = {alpha:.1f} deg, k_req = {k_req:.4f} 1/m")
        ax.set_xlabel("gear")
        ax.set_ylabel("actual curvature, 1/m")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend()
    fig.suptitle("Steady turns: actual curvature (the path's, yaw rate / |v|) per gear")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
