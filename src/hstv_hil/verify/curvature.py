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

The envelope (``envelope_gears``; the CLI runs every gear and R): the paper's law on the slip
map and, with a gyro, the feedback law, at every point of ``verify.envelope``'s grid, midway
between its points, and beyond its speeds; per region the worst |k_actual / k_req - 1|, and a
verdict (``failures``): every turn of both laws within CURVATURE_TARGET and steady.

Steady state: the last second of a 20 s run (steering ramped in from 0.5 s to 1.5 s; 30 s beyond
the map's lowest speed, where the clutch slips); the run is
flagged unsteady if, over its last 2 s, the speed or the yaw rate still changes by more than
0.5 % of its value, or the side velocity by more than 0.5 % of the speed (a sideslip still
growing).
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
from hstv_hil.model.params import GRAVITY_M_S2, VehicleParams
from hstv_hil.model.plant import InitialState, actual_curvature, theoretical_curvature
from hstv_hil.model.state import A, S
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, DriverTimeline
from hstv_hil.signals import Fault, Mode
from hstv_hil.verify.envelope import HSSM_RESERVE, LATERAL_FRACTION, envelope, gear_speed

#: paper+no-gyro: the feedback enabled without a gyro, i.e. the calibration's slip correction
#: applied as a feed-forward (the curvature is not observable)
LAWS = ("hard-link", "paper", "paper+feedback", "paper+no-gyro")
#: summary key -> law: max |k_actual / k_req - 1| over its turns
SUMMARY_LAWS = {
    "cs_max_rel_dev": "paper",
    "fb_max_rel_dev": "paper+feedback",
    "no_gyro_max_rel_dev": "paper+no-gyro",
}
#: the envelope's regions (verify.envelope): forward gears at the fit's points, midway between
#: them, beyond the map's speeds; R's turns, all three kinds, are "reverse"
ENVELOPE_REGIONS = ("grid", "between", "beyond_speed", "reverse")
#: the laws run over the envelope: the slip map alone, and with the gyro's feedback
ENVELOPE_LAWS = {"paper": "cs_max_rel_dev", "paper+feedback": "fb_max_rel_dev"}
CURVATURE_TARGET = 0.03  # max |k_actual / k_req - 1| of either law, anywhere in the envelope
NOMINAL_ENGINE_RPM = 1750.0  # each gear is driven at the speed this engine speed gives
LATERAL_ACCEL_MAX_M_S2 = 0.3 * GRAVITY_M_S2
FRACTIONS = (0.3, 0.6, 0.9)
DURATION_S = 20.0
#: the envelope's turns beyond the map's lowest speed: there the launch clutch slips and the
#: speed keeper takes longer to settle (hstv-32t, 5th gear at 7.6 m/s: 22 s)
BEYOND_SPEED_DURATION_S = 30.0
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
    region: str = "gears"  # the gear comparison, or where in the envelope (ENVELOPE_REGIONS)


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


def common_curvature(cal: Calibration, gears: tuple[str, ...]) -> float:
    reach = []
    for g in gears:
        hssm = HSSM_RESERVE * cal.max_curvature_theoretical(g) / cal.slip_ratio
        v = gear_speed(cal, g, NOMINAL_ENGINE_RPM)
        reach.append(min(hssm, LATERAL_ACCEL_MAX_M_S2 / v**2))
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
    log = np.column_stack(  # speed, yaw rate, w_left, w_right, the path's curvature, v_y
        (
            np.hypot(x[:, S.VX], x[:, S.VY]),
            x[:, S.WZ],
            aux[:, A.W_DW_L],
            aux[:, A.W_DW_R],
            actual_curvature(x[:, S.VX], x[:, S.VY], x[:, S.WZ], eps_v),
            x[:, S.VY],
        )
    )
    last = log[-n_avg:].mean(axis=0)
    start = log[-n_window]
    steady = bool(
        abs(log[-1, 0] - start[0]) <= STEADY_TOL * abs(last[0])
        and abs(log[-1, 1] - start[1]) <= STEADY_TOL * abs(last[1])
        and abs(log[-1, 5] - start[5]) <= STEADY_TOL * abs(last[0])
    )
    speed, _, w_left, w_right, k_actual, _ = (float(v) for v in last)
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


def _rel_dev(r: Row) -> float:
    return abs(r.k_actual - r.k_req) / r.k_req


@dataclass(frozen=True)
class CurvatureResult:
    rows: tuple[Row, ...]
    k_common: float
    slip_ratio: float  # L/B
    gyro: bool = True  # False: every law ran without one
    lateral_fraction: float = LATERAL_FRACTION  # the envelope's limit, x mu_y g

    def _of(self, law: str, region: str | None = "gears") -> list[Row]:
        return [r for r in self.rows if r.law == law and region in (None, r.region)]

    def summary(self) -> dict[str, float]:
        """The figures of the laws that ran (``run_curvature`` may run fewer): the gear
        comparison's, and for the envelope's laws the worst turn anywhere and per region."""
        lb = self.slip_ratio
        out = {}
        for key, law in SUMMARY_LAWS.items():
            if rows := self._of(law, None):
                out[key] = max(map(_rel_dev, rows))
        for law, key in ENVELOPE_LAWS.items():
            for region in ENVELOPE_REGIONS:
                if rows := self._of(law, region):
                    out[f"{key}_{region}"] = max(map(_rel_dev, rows))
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

    def failures(self) -> list[str]:
        """The targets missed, one line each: the envelope's laws off by more than
        CURVATURE_TARGET anywhere, or a turn of theirs that did not settle."""
        out = []
        for law in ENVELOPE_LAWS:
            rows = self._of(law, None)
            if bad := [r for r in rows if _rel_dev(r) > CURVATURE_TARGET]:
                w = max(bad, key=_rel_dev)
                out.append(
                    f"{law}: {len(bad)} of {len(rows)} turns off by more than "
                    f"{CURVATURE_TARGET:.0%}; worst {w.region}, gear {w.gear}, "
                    f"{w.speed_mps:.2f} m/s, k_req {w.k_req:.4f} 1/m: "
                    f"|k_act/k_req - 1| = {_rel_dev(w):.4f}"
                )
            if unsteady := [r for r in rows if not r.steady]:
                w = unsteady[0]
                out.append(
                    f"{law}: {len(unsteady)} turns not steady (the first: {w.region}, gear "
                    f"{w.gear}, {w.speed_mps:.2f} m/s, k_req {w.k_req:.4f} 1/m)"
                )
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
            "envelope": (
                f"every gear and R: speeds from the clutch engaged to the governed speed, "
                f"k_req up to {self.lateral_fraction} mu_y g / v^2 and {HSSM_RESERVE} x HSSM "
                f"reach (verify/envelope.py)"
            ),
            "target": CURVATURE_TARGET,
            "failures": self.failures(),
            "all_steady": all(r.steady for r in self.rows),
            "gyro": self.gyro,
        }


def curvature_targets(cal: Calibration, law: SteeringLaw) -> list[tuple[float, float]]:
    """(k_req, steering angle) of the three turns every gear is tested at."""
    k_common = common_curvature(cal, cal.forward_gears)
    return [(f * k_common, law.inverse(f * k_common, 0.0)) for f in FRACTIONS]


@dataclass(frozen=True)
class _Turn:
    gear: str
    k_req: float
    alpha_deg: float
    law: str
    speed_m_s: float
    region: str = "gears"
    duration_s: float = DURATION_S


def run_curvature(
    vehicle: VehicleParams,
    base: ControllerConfig,
    cal: Calibration,
    progress: Callable[[int, int], None] | None = None,
    laws: tuple[str, ...] = LAWS,
    workers: int = 1,
    gyro: bool = True,
    envelope_gears: tuple[str, ...] | None = (),
) -> CurvatureResult:
    """Every gear x angle x law; ``gyro=False`` runs every law without a gyro (the laws
    that need one are left out). ``envelope_gears``: also the envelope's turns of the
    envelope's laws in these gears (None: every gear and R; the fit's lateral limit when the
    calibration says it)."""
    configs = law_configs(base)
    if not gyro:
        laws = tuple(law for law in laws if law != "paper+feedback")
    k_common = common_curvature(cal, vehicle.forward_gears)
    turns = [
        _Turn(g, k_req, alpha, law, gear_speed(cal, g, NOMINAL_ENGINE_RPM))
        for g in vehicle.forward_gears
        for k_req, alpha in curvature_targets(cal, configs["paper"].law)
        for law in laws
    ]
    fraction = cal.fit.lateral_fraction if cal.fit is not None else LATERAL_FRACTION
    k_max = configs["paper"].law.k_max_1_m
    if envelope_gears != ():
        for env in envelope(vehicle, cal, k_max, fraction, envelope_gears):
            turns += [
                _Turn(
                    p.gear,
                    p.k_req,
                    configs[law].law.inverse(p.k_req, 0.0),
                    law,
                    p.speed_m_s,
                    "reverse" if p.gear == "R" else p.region,
                    BEYOND_SPEED_DURATION_S if p.region == "beyond_speed" else DURATION_S,
                )
                for p in env.grid() + env.between() + env.beyond_speed(vehicle, cal)
                for law in ENVELOPE_LAWS
                if law in laws
            ]
    cases = [
        TurnCase(
            vehicle,
            configs[t.law],
            cal,
            t.gear,
            t.alpha_deg,
            t.speed_m_s,
            gyro=gyro and t.law != "paper+no-gyro",
            duration_s=t.duration_s,
        )
        for t in turns
    ]
    rows = tuple(
        Row(
            t.gear,
            t.alpha_deg,
            t.law,
            r.speed_m_s,
            t.k_req,
            r.k_theoretical,
            r.k_actual,
            r.steady,
            t.k_req * r.correction,
            t.region,
        )
        for t, r in zip(turns, run_turns(cases, workers, progress), strict=True)
    )
    return CurvatureResult(rows, k_common, cal.slip_ratio, gyro, fraction)


def plot_curvature(result: CurvatureResult, path: Path) -> None:
    """The gear comparison, one panel per angle; and, where it ran, the envelope: each turn's
    curvature error over its lateral acceleration, by region, against the target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    compared = [r for r in result.rows if r.region == "gears"]
    envelope_rows = [r for r in result.rows if r.region != "gears"]
    alphas = sorted({r.alpha_deg for r in compared})
    n = len(alphas) + bool(envelope_rows)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.0), sharey=False)
    axes = np.atleast_1d(axes)
    styles = {"hard-link": "s--", "paper": "o-", "paper+feedback": "^-", "paper+no-gyro": "v:"}
    for ax, alpha in zip(axes, alphas, strict=False):
        rows = [r for r in compared if r.alpha_deg == alpha]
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
    axes[0].legend()
    if envelope_rows:
        _plot_envelope(axes[-1], envelope_rows)
    fig.suptitle("Steady turns: actual curvature (the path's, yaw rate / |v|) per gear")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_envelope(ax: Any, rows: list[Row]) -> None:
    markers = {"paper": "o", "paper+feedback": "^"}
    for region, colour in zip(ENVELOPE_REGIONS, ("C0", "C1", "C3", "C2"), strict=True):
        for law, marker in markers.items():
            pts = [r for r in rows if r.region == region and r.law == law]
            if pts:
                ax.scatter(
                    [r.speed_mps**2 * r.k_req for r in pts],
                    [100.0 * (r.k_actual / r.k_req - 1.0) for r in pts],
                    s=12,
                    marker=marker,
                    color=colour,
                    alpha=0.7,
                    label=f"{law}, {region}",
                )
    for y in (-100.0 * CURVATURE_TARGET, 100.0 * CURVATURE_TARGET):
        ax.axhline(y, color="k", lw=0.8, ls=":")
    ax.set_title(f"envelope: {len(rows)} turns")
    ax.set_xlabel("lateral acceleration v^2 k_req, m/s^2")
    ax.set_ylabel("k_actual / k_req - 1, %")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="lower left", ncol=2)
