"""Paper stage 1: the real-time plant against a tight Radau reference, on every scenario.

Each scenario is first driven as a user would drive it: open loop (the scripted pump) or with
the controller in the loop, the plant with its real-time integrator settings. The inputs the
plant applied in each 10 ms tick (the controller's commands, the speed keeper's pedal, the
engine's state) are recorded and replayed, held over each tick, into

- scipy's Radau at rtol 1e-8 (the reference),
- the plant's own integrator along a ladder of error tolerances,
- nothing else: the comparison is of integration, for the same inputs.

The mirrored scenario (pump command and steering angle negated) is driven the same way;
left/right symmetry means it must give the same vx, opposite vy and wz, swapped pressures.

Error of a signal a against a reference r on the tick grid, normalised by the reference's
range over the run with a floor (a signal that barely moves is not divided by ~0):

    max_t |a(t) - r(t)| / max(max_t r - min_t r, floor)
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hstv_hil import parallel
from hstv_hil.closedloop import controller_on, run_any
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import REAL_TIME, Trajectory, offline, simulate
from hstv_hil.model.reference import reference_states
from hstv_hil.model.state import S, T
from hstv_hil.scenarios.timetable import Channel, Scenario, load_scenario
from hstv_hil.signals import CommandSource
from hstv_hil.verify.generate import random_drive, random_vehicle, random_vehicle_name, write_case

FloatArray = npt.NDArray[np.float64]
PRESSURE_FLOOR_PA = 1e6
#: Floor of the normalisation of each compared state, in its unit.
FLOOR = {S.VX: 0.1, S.VY: 0.05, S.WZ: 0.01, S.P_PR: PRESSURE_FLOOR_PA, S.P_RET: PRESSURE_FLOOR_PA}
#: (name, state, floor)
SIGNALS = tuple((name, s, FLOOR[s]) for name, s in (("vx", S.VX), ("vy", S.VY), ("wz", S.WZ)))
PRESSURES = (("p_pr", S.P_PR), ("p_ret", S.P_RET))
#: Error tolerances of the convergence ladder, loosest first; the real-time one is among them.
LADDER_RTOL = (1e-2, 1e-3, 1e-4, 1e-5)
#: Below this the ladder's error is at the reference's own accuracy and no longer has to fall.
CONVERGED_FLOOR = 1e-6
#: Mirror images: (state, sign, the state it maps onto)
MIRROR = (
    (S.VX, 1.0, S.VX),
    (S.VY, -1.0, S.VY),
    (S.WZ, -1.0, S.WZ),
    (S.P_PR, 1.0, S.P_RET),
    (S.P_RET, 1.0, S.P_PR),
)


def normalised_error(a: FloatArray, ref: FloatArray, floor: float) -> float:
    scale = max(float(np.ptp(ref)), floor)
    return float(np.max(np.abs(a - ref)) / scale)


def mirrored(scenario: Scenario) -> Scenario:
    """The same scenario turning the other way: pump command and steering angle negated."""

    def flip(c: Channel | None) -> Channel | None:
        return None if c is None else Channel(t_s=c.t_s, value=tuple(-v for v in c.value))

    ch = scenario.channels
    return dataclasses.replace(
        scenario,
        name=f"{scenario.name} (mirrored)",
        channels=dataclasses.replace(
            ch, pump_h=flip(ch.pump_h), steering_deg=flip(ch.steering_deg)
        ),
    )


def motion_error(states: FloatArray, ref: FloatArray) -> float:
    """The worst of vx, vy, wz."""
    return max(normalised_error(states[:, s], ref[:, s], f) for _, s, f in SIGNALS)


def signal_errors(states: FloatArray, ref: FloatArray) -> dict[str, float]:
    out = {name: normalised_error(states[:, s], ref[:, s], f) for name, s, f in SIGNALS}
    for name, s in PRESSURES:
        out[name] = normalised_error(states[:, s], ref[:, s], PRESSURE_FLOOR_PA)
    return out


def mirror_difference(states: FloatArray, mirror: FloatArray) -> float:
    """Largest normalised difference between a run and its mirror image's mirror image."""
    return max(
        normalised_error(sign * mirror[:, t], states[:, s], FLOOR[s]) for s, sign, t in MIRROR
    )


@dataclass(frozen=True)
class Stage1Result:
    scenario: str
    closed_loop: bool
    t_s: FloatArray
    real_time: Trajectory  # as driven, real-time integrator settings
    ladder: dict[float, FloatArray]  # rtol -> states on the tick grid (same inputs)
    reference: FloatArray  # Radau
    mirror: FloatArray  # the mirrored scenario's states, real-time settings
    reference_rtol: float
    relief_pa: float
    override_pa: float
    wall_s: dict[str, float]

    def errors(self) -> dict[str, float]:
        return signal_errors(self.real_time.states, self.reference)

    def ladder_errors(self) -> list[float]:
        """Worst of vx, vy, wz against the reference at each rung, loosest first."""
        return [
            motion_error(self.ladder[r], self.reference) for r in sorted(self.ladder, reverse=True)
        ]

    def monotone(self) -> bool:
        e = self.ladder_errors()
        return all(b < a or b <= CONVERGED_FLOOR for a, b in itertools.pairwise(e))

    def row(self) -> dict[str, object]:
        """The scenario's figures, with its verdict (``targets_met``) and, under ``_evals``,
        every tick's derivative evaluations (for ``summarise``, which leaves them out of its
        ``scenarios``)."""
        st = self.real_time.stats
        p = self.real_time.states[:, [S.P_PR, S.P_RET]]
        e = self.errors()
        out: dict[str, object] = {
            "scenario": self.scenario,
            "closed_loop": self.closed_loop,
            **{f"{k}_rel_err": v for k, v in e.items()},
            "ladder_rtol": sorted(self.ladder, reverse=True),
            "ladder_rel_err": self.ladder_errors(),
            "convergence_monotone": self.monotone(),
            "mirror_rel_diff": mirror_difference(self.real_time.states, self.mirror),
            "yaw_rate_peak_rad_s": float(np.abs(self.real_time.states[:, S.WZ]).max()),
            "pressure_min_pa": float(p.min()),
            "pressure_max_pa": float(p.max()),
            "pressure_max_reference_pa": float(self.reference[:, [S.P_PR, S.P_RET]].max()),
            "pressure_over_relief_pa": max(0.0, float(p.max()) - self.relief_pa),
            "substeps_max_per_tick": int(st[:, T.SUBSTEPS].max()),
            "rhs_evals_median_per_tick": float(np.median(st[:, T.RHS_EVALS])),
            "rhs_evals_p99_per_tick": float(np.percentile(st[:, T.RHS_EVALS], 99)),
            "cap_hit_ticks": int(st[:, T.CAP_HIT].sum()),
            "check_failed_ticks": int(st[:, T.CHECK_FAILED].sum()),
            "checked_ticks": int((st[:, T.CHECK_PASSES] > 0).sum()),
            "engine_stalls": int(st[:, T.STALLED].sum()),
            "relief_override_pa": self.override_pa,
            "wall_s": {k: round(v, 2) for k, v in self.wall_s.items()},
        }
        out["targets_met"] = row_targets(out)
        out["_evals"] = st[:, T.RHS_EVALS].tolist()
        return out


def run_stage1(
    params: VehicleParams,
    scenario: Scenario,
    controller: Callable[[], CommandSource] | None = None,
    rtol: float = 1e-8,
    ladder: Sequence[float] = LADDER_RTOL,
    progress: Callable[[int, int], None] | None = None,
) -> Stage1Result:
    """``controller`` makes a fresh controller (closed-loop scenarios need one)."""
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    driven = run_any(params, scenario, controller() if controller else None)
    mirror = run_any(params, mirrored(scenario), controller() if controller else None)
    wall["driven"] = time.perf_counter() - t0
    x0, inputs = driven.states[0], driven.inputs
    runs: dict[float, FloatArray] = {}
    t0 = time.perf_counter()
    for r in ladder:
        runs[r] = simulate(params, x0, inputs, integrator=offline(r), replay_engine=True).states
    wall["ladder"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = reference_states(params, x0, inputs, driven.t_s[1], rtol=rtol, progress=progress)
    wall["reference"] = time.perf_counter() - t0
    return Stage1Result(
        scenario=scenario.name,
        closed_loop=scenario.needs_controller,
        t_s=driven.t_s,
        real_time=driven,
        ladder=runs,
        reference=ref,
        mirror=mirror.states,
        reference_rtol=rtol,
        relief_pa=params.hydrostatics.relief_pressure_pa,
        override_pa=params.hydrostatics.relief_override_pa,
        wall_s=wall,
    )


MOTION_TARGET = 0.01  # worst of vx, vy, wz against the reference
PRESSURE_TARGET = 0.02  # worst of the line pressures


def _motion(row: dict[str, Any]) -> float:
    return max(float(row[f"{n}_rel_err"]) for n, _, _ in SIGNALS)


def _pressure(row: dict[str, Any]) -> float:
    return max(float(row[f"{n}_rel_err"]) for n, _ in PRESSURES)


#: The targets (issues 12, 24): the summary's figure of that name -> (the row's test, the text).
TARGETS: dict[str, tuple[Callable[[dict[str, Any]], bool], str]] = {
    "worst_rel_err": (lambda r: _motion(r) <= MOTION_TARGET, f"<= {MOTION_TARGET:g}"),
    "worst_pressure_rel_err": (
        lambda r: _pressure(r) <= PRESSURE_TARGET,
        f"<= {PRESSURE_TARGET:g}",
    ),
    "pressure_min_pa": (lambda r: r["pressure_min_pa"] >= 0.0, ">= 0"),
    "pressure_over_relief_max_pa": (
        lambda r: r["pressure_over_relief_pa"] <= r["relief_override_pa"],
        "<= the vehicle's relief override",
    ),
    "mirror_max_rel_diff": (lambda r: r["mirror_rel_diff"] <= 1e-9, "<= 1e-9"),
    "convergence_monotone": (lambda r: bool(r["convergence_monotone"]), "true"),
    "cap_hit_ticks": (lambda r: r["cap_hit_ticks"] == 0, "0"),
}


def row_targets(row: dict[str, Any]) -> dict[str, bool]:
    """Which targets one scenario's row meets."""
    return {name: test(row) for name, (test, _) in TARGETS.items()}


def worst_row(rows: Sequence[dict[str, Any]]) -> int:
    """The index of the case farthest from its error targets (capped ticks count extra):
    the one ``--random`` plots."""

    def badness(r: dict[str, Any]) -> float:
        over = max(_motion(r) / MOTION_TARGET, _pressure(r) / PRESSURE_TARGET)
        return over + float(r["cap_hit_ticks"])

    return max(range(len(rows)), key=lambda i: badness(rows[i]))


def summarise(rows: Sequence[dict[str, object]]) -> dict[str, object]:
    """The top-level figures over scenario rows (each with its vehicle's ``relief_override_pa``
    and ``targets_met``), as ``verify stage1 --json`` prints them (targets in docs/model.md)."""

    def worst(key: str) -> float:
        return max(float(row[key]) for row in rows)  # type: ignore[arg-type]

    evals = np.concatenate([np.asarray(row["_evals"]) for row in rows if "_evals" in row])
    out: dict[str, object] = {
        "integrator": REAL_TIME.describe(),
        "cases": len(rows),
        "cases_failed": len([r for r in rows if not all(r["targets_met"].values())]),  # type: ignore[attr-defined]
        "worst_rel_err": max(worst(f"{n}_rel_err") for n, _, _ in SIGNALS),
        "worst_pressure_rel_err": max(worst(f"{n}_rel_err") for n, _ in PRESSURES),
        "pressure_min_pa": min(float(row["pressure_min_pa"]) for row in rows),  # type: ignore[arg-type]
        "pressure_over_relief_max_pa": worst("pressure_over_relief_pa"),
        "relief_override_pa": min(float(row["relief_override_pa"]) for row in rows),  # type: ignore[arg-type]
        "mirror_max_rel_diff": worst("mirror_rel_diff"),
        "convergence_monotone": all(bool(row["convergence_monotone"]) for row in rows),
        "substeps_max_per_tick": int(worst("substeps_max_per_tick")),
        "cap_hit_ticks": int(sum(int(row["cap_hit_ticks"]) for row in rows)),  # type: ignore[call-overload]
        "check_failed_ticks": int(sum(int(row["check_failed_ticks"]) for row in rows)),  # type: ignore[call-overload]
        "rhs_evals_median_per_tick": float(np.median(evals)) if evals.size else 0.0,
        "rhs_evals_p99_per_tick": float(np.percentile(evals, 99)) if evals.size else 0.0,
        "rhs_evals_max_per_tick": int(evals.max()) if evals.size else 0,
        "scenarios": [{k: v for k, v in r.items() if k != "_evals"} for r in rows],
    }
    return out


def targets(summary: dict[str, Any]) -> dict[str, tuple[object, bool, str]]:
    """The summary's figures against their targets: (worst value, met by every case, target);
    each case is judged against its own vehicle (its relief override)."""
    rows = summary["scenarios"]
    out: dict[str, tuple[object, bool, str]] = {}
    for name, (_, text) in TARGETS.items():
        value = summary[name]
        shown = f"{value:.3g}" if isinstance(value, float) else value
        out[name] = (shown, all(r["targets_met"][name] for r in rows), text)
    return out


def plot_stage1(result: Stage1Result, path: Path) -> None:
    """vx, vy (the paper's Figs. 9-10), yaw rate and line pressures against the reference,
    and the normalised error of every rung of the ladder."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = (
        ("vx", (S.VX,), "longitudinal speed v_x, m/s", 1.0, 0.1),
        ("vy", (S.VY,), "transverse speed v_y, m/s", 1.0, 0.05),
        ("wz", (S.WZ,), "yaw rate ω_z, rad/s", 1.0, 0.01),
        ("p", (S.P_PR, S.P_RET), "line pressures, MPa", 1e-6, PRESSURE_FLOOR_PA),
    )
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True, width_ratios=(3, 2))
    t, ref, rt = result.t_s, result.reference, result.real_time.states
    rungs = sorted(result.ladder, reverse=True)
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(rungs)))
    for row, (_name, states, title, unit, floor) in enumerate(rows):
        ax, err = axes[row, 0], axes[row, 1]
        for s in states:
            ax.plot(t, unit * ref[:, s], "k-", lw=2.5, alpha=0.35)
            ax.plot(t, unit * rt[:, s], "r-", lw=0.9)
            scale = max(float(np.ptp(ref[:, s])), floor)
            for r, c in zip(rungs, colours, strict=True):
                err.plot(t, 100 * (result.ladder[r][:, s] - ref[:, s]) / scale, color=c, lw=0.8)
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        err.set_ylabel("error, % of range")
        err.grid(alpha=0.3)
    axes[0, 0].plot([], [], "k-", lw=2.5, alpha=0.35, label="Radau reference")
    axes[0, 0].plot([], [], "r-", lw=0.9, label="real time (as driven)")
    axes[0, 0].legend(loc="best", fontsize=8)
    for r, c in zip(rungs, colours, strict=True):
        axes[0, 1].plot([], [], color=c, label=f"rtol {r:g}")
    axes[0, 1].legend(loc="best", fontsize=8)
    axes[3, 0].set_xlabel("t, s")
    axes[3, 1].set_xlabel("t, s")
    e = result.errors()
    st = result.real_time.stats
    fig.suptitle(
        f"Stage 1, {result.scenario}: real-time plant vs Radau (rtol {result.reference_rtol:g}); "
        f"error vx {100 * e['vx']:.3f} %, vy {100 * e['vy']:.3f} %, wz {100 * e['wz']:.3f} %, "
        f"p {100 * max(e['p_pr'], e['p_ret']):.2f} %; sub-steps/tick max "
        f"{int(st[:, T.SUBSTEPS].max())}"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _run_named(
    args: tuple[VehicleParams, str, ControllerConfig, Calibration, float],
) -> Stage1Result:
    vehicle, name, config, cal, rtol = args
    scenario = load_scenario(name)
    make = (lambda: Controller(config, cal)) if scenario.needs_controller else None
    return run_stage1(vehicle, scenario, make, rtol=rtol)


def run_all(
    vehicle: VehicleParams,
    names: Sequence[str],
    config: ControllerConfig,
    cal: Calibration,
    rtol: float = 1e-8,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[Stage1Result]:
    """Stage 1 of several scenarios on the sweep executor (serial for one worker; results in
    the given order)."""
    jobs = [(vehicle, n, config, cal, rtol) for n in names]
    return parallel.results(
        _run_named, jobs, min(workers, len(jobs)), progress, lambda i: f"stage 1 of {names[i]}"
    )


@dataclass(frozen=True)
class RandomCase:
    """One generated case: a drive (by its seed) on a vehicle (a file's, or drawn by seed)."""

    drive_seed: int
    vehicle_seed: int | None  # None: ``vehicle`` as given
    vehicle: VehicleParams | None
    controller: str
    duration_s: float

    @property
    def vehicle_name(self) -> str:
        if self.vehicle_seed is None:
            assert self.vehicle is not None
            return self.vehicle.name
        return random_vehicle_name(self.vehicle_seed)

    def build(self) -> tuple[VehicleParams, Scenario]:
        vehicle = self.vehicle if self.vehicle_seed is None else random_vehicle(self.vehicle_seed)
        assert vehicle is not None
        return vehicle, random_drive(self.drive_seed, vehicle, self.duration_s)


def run_case(case: RandomCase, ladder: Sequence[float] = LADDER_RTOL) -> Stage1Result:
    vehicle, scenario = case.build()
    config, cal = controller_on(vehicle, case.controller)
    return run_stage1(vehicle, scenario, lambda: Controller(config, cal), ladder=ladder)


def _random_row(case: RandomCase) -> dict[str, object]:
    row = run_case(case).row()
    row["vehicle"] = case.vehicle_name
    row["drive_seed"] = case.drive_seed
    row["vehicle_seed"] = case.vehicle_seed
    return row


def random_cases(
    n: int,
    seed: int,
    vehicle: VehicleParams | None,
    random_vehicles: int,
    controller: str = "paper",
    duration_s: float = 15.0,
) -> list[RandomCase]:
    """n drives, seeded from ``seed``; with random_vehicles M > 0 drive i runs on drawn
    vehicle i mod M, else on ``vehicle``."""
    return [
        RandomCase(
            drive_seed=seed * 100_000 + i,
            vehicle_seed=seed * 1_000 + i % random_vehicles if random_vehicles else None,
            vehicle=None if random_vehicles else vehicle,
            controller=controller,
            duration_s=duration_s,
        )
        for i in range(n)
    ]


def run_random(
    cases: Sequence[RandomCase],
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, object]]:
    """Stage 1 of every generated case on the sweep executor: their rows, in order."""
    return parallel.results(
        _random_row,
        list(cases),
        min(workers, len(cases)),
        progress,
        lambda i: f"random drive {cases[i].drive_seed}",
    )


def write_failures(
    rows: Sequence[dict[str, object]], cases: Sequence[RandomCase], directory: Path
) -> list[str]:
    """Each failing case as a vehicle and a scenario TOML in ``directory``; the commands
    that reproduce them."""
    commands = []
    for row, case in zip(rows, cases, strict=True):
        if all(row["targets_met"].values()):  # type: ignore[attr-defined]
            continue
        vehicle, scenario = case.build()
        v_path, s_path = write_case(directory, vehicle, scenario)
        commands.append(
            f"hstv-hil verify stage1 --vehicle {v_path} --scenario {s_path} "
            f"--controller-config {case.controller}"
        )
    return commands
