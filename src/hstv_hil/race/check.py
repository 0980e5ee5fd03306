"""The analysis's error rates, by simulation (``hstv-hil race analysis-check``).

Synthetic studies with a known truth are made through the Campaign API (a campaign file per
study, laps recorded and stints rated as the window does) and analysed by ``race.analysis``
as ``race report`` analyses a real one. The truth, per lap: a base time, + the driver's
offset (SD ``driver_sd``), + the law's effect (law B is ``effect`` s slower than A; C is as
A), + a driver x law interaction (SD ``interaction_sd``, one draw per stint), + lap noise
(SD ``lap_sd``); ``dnf`` laps per study, at random, are not finished. Ratings (overall of
three integer criteria, 1-10) carry no law effect: a driver's taste and a driver x law term.

Reported, per pair of laws and with a 95 % (Wilson) interval of each rate: the false-positive
rate (pairs with no true difference whose interval excludes 0), the share of those worded
"faster" / "better", the power (pairs with a true difference whose interval excludes 0 on its
side), the coverage of the true difference, and the same false-positive rate for the overall
rating.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.config import ConfigError
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.race.analysis import study
from hstv_hil.race.campaign import Campaign, Rating
from hstv_hil.race.measures import HandlingMeasures
from hstv_hil.race.timing import LapResult

LAWS = (SteeringLaw(name="linear"), SteeringLaw(name="progressive"), SteeringLaw(name="hard-link"))
BASE_LAP_S = 60.0
#: the targets (issue 27): per pair, at most this false-positive rate, at least this coverage
FALSE_POSITIVE_MAX = 0.07
COVERAGE_MIN = 0.93
DNF_LAP_S = 120.0  # a DNF is given the course's time limit (timing.py)
COURSE = "slalom"


@dataclass(frozen=True)
class Truth:
    drivers: int = 6
    laps: int = 5
    interaction_sd: float = 0.8  # s, driver x law
    effect: float = 0.0  # s: law B slower than A (C as A)
    driver_sd: float = 2.0  # s
    lap_sd: float = 0.3  # s
    dnf: int = 0  # DNF laps per study
    rating_interaction_sd: float = 1.0  # points, driver x law

    def __post_init__(self) -> None:
        if self.drivers < 2 or self.laps < 1:
            raise ConfigError(f"drivers = {self.drivers}, laps = {self.laps}: need >= 2 and >= 1")
        if min(self.interaction_sd, self.driver_sd, self.lap_sd, self.rating_interaction_sd) < 0:
            raise ConfigError("a standard deviation is negative")
        if not 0 <= self.dnf < self.drivers * len(LAWS) * self.laps:
            raise ConfigError(f"dnf = {self.dnf}: must leave laps to time")

    def law_effect(self, letter: str) -> float:
        return self.effect if letter == "B" else 0.0


def _lap(n: int, finished: bool, total: float) -> LapResult:
    return LapResult(
        lap=n,
        finished=finished,
        lap_time_s=total if finished else DNF_LAP_S,
        splits_s=(),
        cones_hit=0,
        gates_missed=0,
        missed=(),
        off_course_s=0.0,
        penalty_s=0.0,
        measures=HandlingMeasures(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        path_x_m=(0.0,),
        path_y_m=(0.0,),
    )


def synthetic_study(path: Path, truth: Truth, rng: np.random.Generator) -> Campaign:
    """One study as the window would record it: every driver, every law, rated."""
    c = Campaign.create(path, course=COURSE, laws=LAWS, laps=truth.laps, seed=1)
    stints = [(f"D{i + 1}", letter) for i in range(truth.drivers) for letter in sorted(c.laws)]
    n_laps = len(stints) * truth.laps
    dnfs = set(rng.choice(n_laps, size=truth.dnf, replace=False).tolist()) if truth.dnf else set()
    lap_index = 0
    offsets = {f"D{i + 1}": rng.normal(0.0, truth.driver_sd) for i in range(truth.drivers)}
    tastes = {d: rng.normal(0.0, 1.0) for d in offsets}
    for d in offsets:
        c.add_driver(d)
    for d, letter in stints:
        stint = c.stint_id(d, letter)
        level = BASE_LAP_S + offsets[d] + truth.law_effect(letter)
        level += rng.normal(0.0, truth.interaction_sd)
        for k in range(1, truth.laps + 1):
            ok = lap_index not in dnfs
            c.record_lap(stint, _lap(k, ok, level + rng.normal(0.0, truth.lap_sd)))
            lap_index += 1
        feel = 6.0 + tastes[d] + rng.normal(0.0, truth.rating_interaction_sd)
        marks = [int(np.clip(round(feel + rng.normal(0.0, 0.5)), 1, 10)) for _ in range(3)]
        c.rate(stint, Rating(marks[0], marks[1], marks[2]))
    return c


def _rate(hits: int, n: int) -> dict[str, float | int | None]:
    """A rate with its 95 % Wilson interval (what ``studies`` simulations can tell)."""
    if n == 0:
        return {"rate": None, "low": None, "high": None, "n": 0}  # no such pairs
    z, p = 1.96, hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return {"rate": round(p, 4), "low": round(centre - half, 4), "high": round(centre + half, 4),
            "n": n}  # fmt: skip


def run_check(
    truth: Truth,
    studies: int,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    null = null_hits = null_words = effect = power = covered = total = 0
    rating_null = rating_hits = 0
    methods: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="hstv-analysis-check-") as tmp:
        for i in range(studies):
            path = Path(tmp) / f"study-{i}.sqlite"
            with synthetic_study(path, truth, rng) as campaign:
                analyses = {a.measure.name: a for a in study(campaign, automatic=False)}
            path.unlink()
            score = analyses["lap time + penalties"]
            methods[score.method] = methods.get(score.method, 0) + 1
            for x in score.contrasts:
                true = truth.law_effect(x.a) - truth.law_effect(x.b)
                total += 1
                covered += x.low <= true <= x.high
                if true == 0.0:
                    null += 1
                    null_hits += x.low > 0 or x.high < 0
                    null_words += "faster than" in x.verdict or "better than" in x.verdict
                else:
                    effect += 1
                    power += x.high < 0 if true < 0 else x.low > 0
            for x in analyses["rating: overall"].contrasts:
                rating_null += 1
                rating_hits += x.low > 0 or x.high < 0
            if progress is not None:
                progress(i + 1, studies)
    return {
        "truth": asdict(truth),
        "studies": studies,
        "seed": seed,
        "pairs_per_study": len(LAWS) * (len(LAWS) - 1) // 2,
        "false_positive_rate": _rate(null_hits, null),
        "worded_without_a_difference": _rate(null_words, null),
        "power": _rate(power, effect),
        "coverage": _rate(covered, total),
        "rating_false_positive_rate": _rate(rating_hits, rating_null),
        "methods": methods,
    }


def verdict_failures(out: dict[str, Any]) -> list[str]:
    """The targets missed by the simulated rates (point estimates; their intervals beside)."""
    failures = []
    for key, limit, too_high in (
        ("false_positive_rate", FALSE_POSITIVE_MAX, True),
        ("rating_false_positive_rate", FALSE_POSITIVE_MAX, True),
        ("coverage", COVERAGE_MIN, False),
    ):
        r = out[key]
        if r["rate"] is not None and (r["rate"] > limit if too_high else r["rate"] < limit):
            target = f"{'<=' if too_high else '>='} {limit}"
            failures.append(
                f"{key} {r['rate']:.3f} [{r['low']:.3f}, {r['high']:.3f}], target {target}"
            )
    return failures
