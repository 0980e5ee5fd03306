"""An ECU calibration from a vehicle file (``hstv-hil calibrate [--fit-slip]``).

Geometry, the ratios of every gear and the hydrostatics are copied from the vehicle file. The
no-gyro slip correction is fitted: the paper's law (no feedback) drives steady turns in every
gear at the three curvatures of ``verify curvature``; each turn gives the factor by which
Eq. 13's model (B/L) k_theoretical overstates the actual curvature, and the calibration takes
their median. The spread over gears and curvatures is reported: one constant cannot follow it.

``--fit-slip`` fits the slip map as well: per gear that drives (forward and R) a table of the
correction c over speed x required curvature (the law commands c k_req), from steady turns of
the paper's law at every point of the envelope (``verify.envelope``: each gear's speeds from
the clutch engaged to the governed speed, curvatures up to LATERAL_FRACTION (0.6, or
``--lateral-fraction``) x mu_y g / v^2 and the HSSM's reach), no gyro. A cell of the table
beyond what its speed allows is not driven: the edge cells are solved from points on the
envelope's boundary, the rest continue their row (``_slip_map``). The correction a point needs
depends on the
slip at the curvature actually driven, so the map is found by repetition: start from c = 1
(Eq. 13 alone), run every point with the map so far, correct each point's c (k_req / k_actual
the first time, then the secant through the last two runs), until every point is within
FIT_TOLERANCE or FIT_PASSES runs are spent. Then the map is checked midway between its points,
where it interpolates (BETWEEN_TOLERANCE).
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hstv_hil.closedloop import calibration_from_vehicle
from hstv_hil.control.calibration import (
    SLIP_CORRECTION_RANGE,
    Calibration,
    FitQuality,
    GearSlipMap,
)
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.model.params import VehicleParams
from hstv_hil.verify.curvature import TurnCase, law_configs, run_curvature, run_turns
from hstv_hil.verify.envelope import LATERAL_FRACTION, GearEnvelope, Point, envelope

FIT_TOLERANCE = 0.005  # max |k_act/k_req - 1| at the map's points
BETWEEN_TOLERANCE = 0.015  # ... between them, where the map interpolates
FIT_PASSES = 6
SECANT_MAX_STEP = 3.0

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Measured:
    """Each point's |k_act/k_req - 1| and whether its turn was steady."""

    points: tuple[Point, ...]
    deviations: tuple[float, ...]
    steady: tuple[bool, ...]

    @property
    def worst(self) -> tuple[Point, float]:
        i = max(range(len(self.deviations)), key=lambda k: self.deviations[k])
        return self.points[i], self.deviations[i]


@dataclass(frozen=True)
class SlipFit:
    calibration: Calibration
    factors: tuple[float, ...]  # (B/L) k_theoretical / k_actual of every steady turn
    all_steady: bool
    passes: tuple[float, ...] = ()  # slip map: max |k_act/k_req - 1| on the grid, each run
    between_max_rel_dev: float | None = None  # ... between the grid's points, final map
    grid: Measured | None = None  # the final map at its points
    between: Measured | None = None  # ... and between them

    def failures(self) -> list[str]:
        """What the slip map misses, one line each (none: it meets every target)."""
        out = []
        for name, measured, tolerance in (
            ("at the map's points", self.grid, FIT_TOLERANCE),
            ("between the points", self.between, BETWEEN_TOLERANCE),
        ):
            if measured is None:
                continue
            bad = [
                (d, p) for p, d in zip(measured.points, measured.deviations, strict=True)
                if d > tolerance
            ]  # fmt: skip
            if bad:
                d, p = max(bad, key=lambda e: e[0])
                out.append(
                    f"{name}: {len(bad)} of {len(measured.points)} turns off by more than "
                    f"{tolerance:.1%}; worst {p}: |k_act/k_req - 1| = {d:.4f}"
                )
            unsteady = [p for p, ok in zip(measured.points, measured.steady, strict=True) if not ok]
            if unsteady:
                out.append(f"{name}: {len(unsteady)} turns not steady (the first: {unsteady[0]})")
        return out

    @property
    def steady_fraction(self) -> float:
        flags = [f for m in (self.grid, self.between) if m is not None for f in m.steady]
        return sum(flags) / len(flags) if flags else 1.0

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "vehicle": self.calibration.vehicle,
            "slip_correction": round(self.calibration.slip_correction, 5),
            "slip_factor_min": round(min(self.factors), 5),
            "slip_factor_max": round(max(self.factors), 5),
            "turns": len(self.factors),
            "all_steady": self.all_steady,
        }
        if self.passes:
            maps = self.calibration.slip_map
            out["slip_map"] = {
                "gears": [m.gear for m in maps],
                "points": sum(len(m.correction) for m in maps),
                "correction_min": round(min(min(m.correction) for m in maps), 5),
                "correction_max": round(max(max(m.correction) for m in maps), 5),
                "grid_max_rel_dev_per_pass": [round(p, 5) for p in self.passes],
                "grid_max_rel_dev": round(self.passes[-1], 5),
                "between_max_rel_dev": round(self.between_max_rel_dev or 0.0, 5),
                "tolerance": FIT_TOLERANCE,
                "between_tolerance": BETWEEN_TOLERANCE,
                "steady_fraction": round(self.steady_fraction, 4),
                "failures": self.failures(),
            }
        return out


def fit_calibration(
    vehicle: VehicleParams,
    config: ControllerConfig,
    progress: Progress | None = None,
    workers: int = 1,
) -> SlipFit:
    base = calibration_from_vehicle(vehicle)
    result = run_curvature(
        vehicle, config, base, progress=progress, laws=("paper",), workers=workers
    )
    b_over_l = 1.0 / base.slip_ratio
    factors = tuple(b_over_l * r.k_theoretical / r.k_actual for r in result.rows)
    cal = dataclasses.replace(base, slip_correction=statistics.median(factors))
    return SlipFit(cal, factors, all(r.steady for r in result.rows))


def _deviations(
    vehicle: VehicleParams,
    config: ControllerConfig,
    cal: Calibration,
    points: list[Point],
    workers: int,
    progress: Progress | None,
) -> tuple[list[float], Measured]:
    """k_actual / k_req of the paper's law, no gyro, at each point; and what they measure."""
    paper = law_configs(config)["paper"]
    cases = [
        TurnCase(vehicle, paper, cal, p.gear, paper.law.inverse(p.k_req, 0.0), p.speed_m_s, False)
        for p in points
    ]
    results = run_turns(cases, workers, progress)
    ratios = [r.k_actual / p.k_req for r, p in zip(results, points, strict=True)]
    measured = Measured(
        tuple(points), tuple(abs(r - 1.0) for r in ratios), tuple(r.steady for r in results)
    )
    return ratios, measured


def _next_corrections(
    c: list[float], r: list[float], before: tuple[list[float], list[float]] | None
) -> list[float]:
    """Each point's next correction: c / r (r = k_actual / k_req) the first time; then the
    secant through this run and the one before, which also follows how the slip grows with
    the curvature commanded (c / r alone converges only linearly: ~3x per run). The secant's
    step is bounded (at most SECANT_MAX_STEP x c / r's) and the result kept in the plausible
    range: near the friction limit r barely moves with c, and an unbounded secant leaps."""
    lo, hi = SLIP_CORRECTION_RANGE
    out = []
    for n, (ci, ri) in enumerate(zip(c, r, strict=True)):
        plain = ci / ri
        step = plain - ci
        if before is not None:
            c0, r0 = before[0][n], before[1][n]
            if ri != r0 and (ci - c0) / (ri - r0) > 0:  # r rises with c: else c / r
                bound = SECANT_MAX_STEP * abs(step)
                step = min(max((1.0 - ri) * (ci - c0) / (ri - r0), -bound), bound)
        out.append(min(max(ci + step, lo), hi))
    return out


def _as_written(value: float) -> float:
    """The value as the calibration file holds it (6 significant digits): the fit measures
    the map the ECU will be given, not a more precise one."""
    return float(f"{value:.6g}")


def _slip_map(cal: Calibration, envelopes: tuple[GearEnvelope, ...], c: list[float]) -> Calibration:
    """The map of these corrections (one per point of the envelopes' ``grid()``, in order):
    each gear's table on its envelope's axes, the edge cells solved so that the map gives
    their boundary point's correction, any other cell beyond the envelope continuing its
    speed's row (``_extended``)."""
    maps, n = [], 0
    for env in envelopes:
        cells, edges = env.cells(), env.edges()
        mine, n = c[n : n + len(cells) + len(edges)], n + len(cells) + len(edges)
        table: list[list[float | None]] = [[None] * len(env.curvatures_1_m) for _ in env.speeds_m_s]
        for (i, j), ci in zip(cells, mine, strict=False):
            table[i][j] = ci
        for ((i, j), p), ci in zip(edges, mine[len(cells) :], strict=True):
            table[i][j] = _edge_value(env, table, i, j, p, ci)
        rows = [_extended(env.curvatures_1_m, row) for row in table]
        maps.append(
            GearSlipMap(
                env.gear,
                tuple(_as_written(abs(v)) for v in env.speeds_m_s),
                tuple(map(_as_written, env.curvatures_1_m)),
                tuple(_as_written(x) for row in rows for x in row),
            )
        )
    return dataclasses.replace(cal, slip_map=tuple(maps))


def _edge_value(
    env: GearEnvelope, table: list[list[float | None]], i: int, j: int, p: Point, c: float
) -> float:
    """Corner (i, j) of the cell below and left of it such that the cell's bilinear value at
    the boundary point p is c (on the axes as written: the solve amplifies their rounding)."""
    v0, v1 = (_as_written(abs(v)) for v in env.speeds_m_s[i - 1 : i + 1])
    k0, k1 = (_as_written(k) for k in env.curvatures_1_m[j - 1 : j + 1])
    fi, fj = (abs(p.speed_m_s) - v0) / (v1 - v0), (p.k_req - k0) / (k1 - k0)
    c00, c10, c01 = table[i - 1][j - 1], table[i][j - 1], table[i - 1][j]
    assert c00 is not None and c10 is not None and c01 is not None  # the cell's inside corners
    rest = (1 - fi) * (1 - fj) * c00 + fi * (1 - fj) * c10 + (1 - fi) * fj * c01
    lo, hi = SLIP_CORRECTION_RANGE
    return min(max((c - rest) / (fi * fj), lo), hi)


def _extended(ks: tuple[float, ...], row: list[float | None]) -> list[float]:
    """The row's unfitted tail (None) on the line through its last two values, held where
    that line falls (the slip grows with the curvature), kept in the plausible range."""
    n = next((m for m, x in enumerate(row) if x is None), len(row))
    known = [x for x in row[:n] if x is not None]
    if n == len(row):
        return known
    if n == 1:
        return [known[0]] * len(row)
    slope = max(0.0, (known[-1] - known[-2]) / (ks[n - 1] - ks[n - 2]))
    lo, hi = SLIP_CORRECTION_RANGE
    tail = [min(max(known[-1] + slope * (k - ks[n - 1]), lo), hi) for k in ks[n:]]
    return known + tail


def fit_slip_map(
    vehicle: VehicleParams,
    config: ControllerConfig,
    progress: Progress | None = None,
    workers: int = 1,
    say: Callable[[str], None] | None = None,
    lateral_fraction: float = LATERAL_FRACTION,
    gears: tuple[str, ...] | None = None,
) -> SlipFit:
    """The constant correction (as ``fit_calibration``) and the slip map (module docstring)
    over these gears' envelopes (None: every gear that drives)."""
    constant = fit_calibration(vehicle, config, progress, workers)
    base = dataclasses.replace(constant.calibration, slip_map=())
    k_max = law_configs(config)["paper"].law.k_max_1_m
    envelopes = envelope(vehicle, base, k_max, lateral_fraction, gears)
    points = [p for env in envelopes for p in env.grid()]
    correction = [1.0] * len(points)
    cal, passes = base, []
    history: tuple[list[float], list[float]] | None = None
    for n in range(FIT_PASSES):
        ratios, grid_measured = _deviations(vehicle, config, cal, points, workers, progress)
        passes.append(max(abs(r - 1.0) for r in ratios))
        if say is not None:
            say(f"slip map run {n + 1}: grid max |k_act/k_req - 1| = {passes[-1]:.4f}")
        if passes[-1] <= FIT_TOLERANCE and cal.slip_map:
            break
        if n == FIT_PASSES - 1:
            break  # the last map run is the one measured: keep it
        correction, history = _next_corrections(correction, ratios, history), (correction, ratios)
        cal = _slip_map(base, envelopes, correction)
    between = [p for env in envelopes for p in env.between()]
    _, between_measured = _deviations(vehicle, config, cal, between, workers, progress)
    between_dev = between_measured.worst[1]
    if say is not None:
        say(f"slip map between the grid's points: max |k_act/k_req - 1| = {between_dev:.4f}")
    fit = SlipFit(
        cal,
        constant.factors,
        constant.all_steady and all(grid_measured.steady) and all(between_measured.steady),
        tuple(passes),
        between_dev,
        grid_measured,
        between_measured,
    )
    quality = FitQuality(
        grid_max_rel_dev=_as_written(passes[-1]),
        between_max_rel_dev=_as_written(between_dev),
        steady_fraction=_as_written(fit.steady_fraction),
        lateral_fraction=lateral_fraction,
        grid_tolerance=FIT_TOLERANCE,
        between_tolerance=BETWEEN_TOLERANCE,
    )
    return dataclasses.replace(fit, calibration=dataclasses.replace(cal, fit=quality))


def forced(fit: SlipFit) -> SlipFit:
    """The fit marked as written past its tolerance (``calibrate --force``)."""
    quality = fit.calibration.fit
    assert quality is not None
    marked = dataclasses.replace(quality, forced=True)
    return dataclasses.replace(fit, calibration=dataclasses.replace(fit.calibration, fit=marked))


def _toml_value(value: object) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def calibration_toml(fit: SlipFit) -> str:
    """The calibration file, commented like the shipped ones."""
    c = fit.calibration
    lines = [
        f"# The ECU's calibration for the {c.vehicle} vehicle, written by `hstv-hil calibrate`",
        "# from its vehicle file: geometry, every gear's ratio, the hydrostatics, and the no-gyro",
        f"# slip correction fitted from {len(fit.factors)} steady turns (factors "
        f"{min(fit.factors):.3f} .. {max(fit.factors):.3f}, median taken).",
        f'vehicle = "{c.vehicle}"',
    ]
    if c.fit is not None and c.fit.forced:
        lines.insert(0, "# FORCED: written with --force although the fit missed its targets:")
        lines[1:1] = [f"#   {line}" for line in fit.failures()]
    for f in dataclasses.fields(Calibration):
        if f.name in ("vehicle", "slip_map", "fit"):
            continue
        doc = f.metadata.get("doc", "")
        lines.append(
            f"{f.name} = {_toml_value(getattr(c, f.name))}" + (f"  # {doc}" if doc else "")
        )
    if c.slip_map:
        lines += [
            "",
            "# The slip map (`hstv-hil calibrate --fit-slip`): per gear (forward and R) the",
            "# correction c the law applies to k_req (k_cmd = c k_req), over |speed| (m/s) x",
            "# |k_req| (1/m), one row of `correction` per speed; bilinear between the points;",
            "# beyond the speeds read at the same lateral acceleration, beyond the curvatures",
            "# held (docs/control.md). Fitted over each gear's envelope: the clutch engaged to the",
            f"# governed speed, k_req up to {c.fit.lateral_fraction if c.fit else ''} mu_y g / v^2 "
            "and the HSSM's reach; cells beyond it continue their row.",
            f"# Fitted to {FIT_TOLERANCE} at the points in {len(fit.passes)} runs (grid max "
            f"|k_act/k_req - 1| per run: {', '.join(f'{p:.4f}' for p in fit.passes)}); between",
            f"# them {fit.between_max_rel_dev:.4f}.",
        ]
        if c.fit is not None:
            lines += ["", "# How well the map meets its targets (calibrate --fit-slip)", "[fit]"]
            lines += [
                f"{f.name} = {str(v).lower() if isinstance(v, bool) else _toml_value(v)}"
                for f in dataclasses.fields(c.fit)
                for v in [getattr(c.fit, f.name)]
            ]
        for m in c.slip_map:
            lines += ["[[slip_map]]", f'gear = "{m.gear}"']
            lines.append(f"speed_m_s = {_toml_value(m.speed_m_s)}")
            lines.append(f"curvature_1_m = {_toml_value(m.curvature_1_m)}")
            nk = len(m.curvature_1_m)
            rows = [m.correction[i : i + nk] for i in range(0, len(m.correction), nk)]
            lines.append("correction = [")
            lines += [f"    {', '.join(f'{v:.6g}' for v in row)}," for row in rows]
            lines.append("]")
    return "\n".join(lines) + "\n"


def write_calibration(fit: SlipFit, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(calibration_toml(fit), encoding="utf-8")
    tmp.replace(path)  # never a half-written calibration


def fit_on_first_use(vehicle: VehicleParams) -> None:
    """Fit the slip map of a vehicle that names no calibration and cache it where
    ``closedloop.calibration_for`` looks (``closedloop.FIT_ON_FIRST_USE``, set by the CLI):
    one line before, the misses after (a fit past its tolerance is cached marked forced: the
    run needs a calibration, and the file says what it is worth)."""
    from hstv_hil.closedloop import fitted_calibration_path
    from hstv_hil.control.controller import load_controller_config

    path = fitted_calibration_path(vehicle)
    print(
        f"hstv-hil: {vehicle.name} names no calibration: fitting its slip map once "
        f"(steady turns over every gear, about 1-2 min; cached in {path})",
        file=sys.stderr,
        flush=True,
    )
    fit = fit_slip_map(vehicle, load_controller_config("paper"))
    failures = fit.failures()
    for line in failures:
        print(f"hstv-hil: warning: the fitted slip map misses its target {line}", file=sys.stderr)
    write_calibration(forced(fit) if failures else fit, path)
