"""The limit test (``hstv-hil race limit``): for each law, the highest entry speed at which
the automatic driver gets through an open course without a penalty, ISO 3888-1 style.

At a speed v the course is driven once from its run-up at v, in the vehicle's gear for v,
the driver holding v (its slowing for bends is switched off: the entry speed is the test's
variable, not the driver's choice). A run is *clean* when it finishes with no cone hit, no
gate missed and no time off the course. The limit is found by bisection between a low and a
high speed to ``tolerance_kmh``: the highest clean speed seen with an unclean one at most
that much above it. Bisection assumes one threshold; a law clean again above an unclean
speed would go unseen (the speeds tried are kept in the result, to look at). Each seed gives
the driver's imprecision another draw (its steering noise); the limit is reported as the
mean and spread (max - min) over the seeds, with the path error and the peak lateral
acceleration of the clean run at each seed's limit, averaged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hstv_hil.config import ConfigError, spec
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.model.params import VehicleParams
from hstv_hil.race.driver import AutoDriverConfig
from hstv_hil.race.runner import run_stint
from hstv_hil.race.timing import LapResult
from hstv_hil.scenarios.course import Course, lay_out

HOLD_SPEED_LATERAL_M_S2 = 1e3  # the driver's bend speed limit, out of reach: it holds v


@dataclass(frozen=True)
class LimitSettings:
    low_kmh: float = spec("km/h", gt=0, default=10.0, doc="must be clean, or the law has no limit")
    high_kmh: float = spec("km/h", gt=0, le=80, default=80.0, doc="the top of the search")
    tolerance_kmh: float = spec("km/h", gt=0, le=0.5, default=0.5)
    seeds: int = spec("", ge=1, le=50, default=3)

    def __post_init__(self) -> None:
        if self.high_kmh <= self.low_kmh + self.tolerance_kmh:
            raise ConfigError(
                f"--high {self.high_kmh:g}: must be above --low {self.low_kmh:g} by more than "
                f"the tolerance ({self.tolerance_kmh:g} km/h)"
            )


@dataclass(frozen=True)
class SeedLimit:
    seed: int
    limit_kmh: float | None  # None: not clean even at the low speed
    capped: bool  # clean at the high speed: the limit is above the search
    lap: LapResult | None  # the clean run at the limit
    tried: tuple[tuple[float, bool], ...]  # (speed, clean) in the order tried
    why_none: str = ""  # no limit: what went wrong at the low speed


def penalties_text(lap: LapResult) -> str:
    if not lap.finished:
        return "did not finish"
    return (
        f"{lap.cones_hit} cones hit, {lap.gates_missed} gates missed, "
        f"{lap.off_course_s:.1f} s off the course"
    )


def at_speed(course: Course, vehicle: VehicleParams, speed_kmh: float) -> Course:
    """The course entered at this speed, in the vehicle's gear for it."""
    config = dataclasses.replace(
        course.config, speed_kmh=speed_kmh, gear=vehicle.gear_for_speed(speed_kmh / 3.6)
    )
    return lay_out(config, course.name)


def is_clean(lap: LapResult) -> bool:
    return lap.finished and not lap.cones_hit and not lap.gates_missed and lap.off_course_s == 0


def seed_limit(
    vehicle: VehicleParams,
    controller: ControllerConfig,
    calibration: Calibration,
    law: SteeringLaw,
    course: Course,
    driver: AutoDriverConfig,
    settings: LimitSettings,
    seed: int,
) -> SeedLimit:
    holding = dataclasses.replace(driver, lateral_accel_m_s2=HOLD_SPEED_LATERAL_M_S2)
    tried: list[tuple[float, bool]] = []

    def run(speed: float) -> LapResult:
        course_v = at_speed(course, vehicle, speed)
        lap = run_stint(vehicle, controller, calibration, law, course_v, 1, holding, seed=seed)[0]
        tried.append((speed, is_clean(lap)))
        return lap

    lo, hi = settings.low_kmh, settings.high_kmh
    best = run(lo)
    if not is_clean(best):
        why = f"not clean at {lo:g} km/h: {penalties_text(best)}"
        return SeedLimit(seed, None, False, None, tuple(tried), why)
    top = run(hi)
    if is_clean(top):
        return SeedLimit(seed, hi, True, top, tuple(tried))
    while hi - lo > settings.tolerance_kmh:
        mid = 0.5 * (lo + hi)
        lap = run(mid)
        if is_clean(lap):
            lo, best = mid, lap
        else:
            hi = mid
    return SeedLimit(seed, lo, False, best, tuple(tried))


def _mean(xs: list[float]) -> float | None:
    return round(math.fsum(xs) / len(xs), 4) if xs else None


@dataclass(frozen=True)
class LawLimit:
    law: str
    seeds: tuple[SeedLimit, ...]
    tolerance_kmh: float

    def to_json(self) -> dict[str, object]:
        limits = [s.limit_kmh for s in self.seeds if s.limit_kmh is not None]
        laps = [s.lap for s in self.seeds if s.lap is not None]
        return {
            "limit_kmh": _mean(limits) if len(limits) == len(self.seeds) else None,
            "limit_kmh_spread": round(max(limits) - min(limits), 4) if limits else None,
            "tolerance_kmh": self.tolerance_kmh,
            "seeds": len(self.seeds),
            "limit_kmh_per_seed": [s.limit_kmh for s in self.seeds],
            "above_search": sum(s.capped for s in self.seeds),
            "path_error_rms_m": _mean([lap.measures.path_deviation_rms_m for lap in laps]),
            "peak_ay_m_s2": _mean([lap.measures.lateral_accel_peak_m_s2 for lap in laps]),
            "runs": sum(len(s.tried) for s in self.seeds),
            "no_limit": [s.why_none for s in self.seeds if s.why_none],
        }


def ranked(rows: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, Mapping[str, Any]]]:
    """The laws with a limit (``LawLimit.to_json`` rows, by name or letter), highest first: a
    law with none on some seed has no place (its ``no_limit`` says why)."""
    placed = [(k, r) for k, r in rows.items() if r.get("limit_kmh") is not None]
    return sorted(placed, key=lambda item: -float(item[1]["limit_kmh"]))


def law_limits(
    vehicle: VehicleParams,
    controller: ControllerConfig,
    calibration: Calibration,
    laws: dict[str, SteeringLaw],
    course: Course,
    driver: AutoDriverConfig,
    settings: LimitSettings,
    progress: Callable[[str, SeedLimit], None] | None = None,
) -> list[LawLimit]:
    if course.closed:
        raise ConfigError(
            f"course {course.name}: a limit test needs an open course (entered once at a speed)"
        )
    out = []
    for name, law in laws.items():
        seeds = []
        for seed in range(settings.seeds):
            result = seed_limit(
                vehicle, controller, calibration, law, course, driver, settings, seed
            )
            seeds.append(result)
            if progress is not None:
                progress(name, result)
        out.append(LawLimit(name, tuple(seeds), settings.tolerance_kmh))
    return out
