"""A campaign's numbers per law: means with 95 % confidence intervals, and a ranking that says
when the data cannot separate two laws.

- Objective score: lap time + penalties, over every lap of every driver. Neighbours in the
  ranking are compared by Welch's t-test on their laps.
- Ratings: one per driver and law (the mean of controllability, predictability and effort,
  10 = best). Each driver rates every law, so neighbours are compared by a paired t-test
  across the drivers who rated both.
- Two laws are "not separated" when p >= 0.05, or when either has fewer than two values
  (no spread to weigh the difference against).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from hstv_hil.race.campaign import CRITERIA, Campaign
from hstv_hil.race.timing import LapResult

ALPHA = 0.05


@dataclass(frozen=True)
class Estimate:
    mean: float
    half_width: float  # of the 95 % confidence interval; nan with fewer than 2 values
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Estimate:
        v = np.asarray(values, dtype=float)
        if v.size == 0:
            return cls(math.nan, math.nan, 0)
        if v.size == 1:
            return cls(float(v[0]), math.nan, 1)
        sem = float(np.std(v, ddof=1)) / math.sqrt(v.size)
        return cls(float(v.mean()), float(stats.t.ppf(0.975, v.size - 1)) * sem, int(v.size))

    def text(self, digits: int = 2) -> str:
        if self.n == 0:
            return "-"
        if math.isnan(self.half_width):
            return f"{self.mean:.{digits}f} (n = 1)"
        return f"{self.mean:.{digits}f} ± {self.half_width:.{digits}f}"


@dataclass(frozen=True)
class LawSummary:
    letter: str
    laps: tuple[LapResult, ...]
    ratings: dict[str, dict[str, float]]  # driver -> criterion (and "overall") -> value
    comments: tuple[tuple[str, str], ...]  # (driver, comment)

    def lap_values(self, key: Callable[[LapResult], float]) -> list[float]:
        return [key(lap) for lap in self.laps]

    def rating(self, criterion: str) -> Estimate:
        return Estimate.of([r[criterion] for r in self.ratings.values()])


@dataclass(frozen=True)
class Place:
    letter: str
    value: Estimate
    versus_next: str  # how it compares with the law ranked after it


def summarise(campaign: Campaign, drivers: set[str] | None = None) -> list[LawSummary]:
    """Per law, the laps and ratings of ``drivers`` (all when None)."""
    out = []
    stints = [s for s in campaign.stints() if drivers is None or s.driver in drivers]
    for letter in sorted(campaign.laws):
        mine = [s for s in stints if s.letter == letter]
        ratings = {
            s.driver: {c: float(getattr(s.rating, c)) for c in CRITERIA}
            | {"overall": s.rating.overall}
            for s in mine
            if s.rating is not None
        }
        out.append(
            LawSummary(
                letter=letter,
                laps=tuple(lap for s in mine for lap in s.laps),
                ratings=ratings,
                comments=tuple(
                    (s.driver, s.rating.comment)
                    for s in mine
                    if s.rating is not None and s.rating.comment
                ),
            )
        )
    return out


def _compare(a: list[float], b: list[float], paired: bool) -> tuple[bool, str]:
    if len(a) < 2 or len(b) < 2:
        return False, "too few values to separate"
    if paired:
        diff = np.asarray(a) - np.asarray(b)
        if np.all(diff == diff[0]):
            p = 0.0 if diff[0] != 0 else 1.0
        else:
            p = float(stats.ttest_rel(a, b).pvalue)
    elif np.std(a) == 0 and np.std(b) == 0:
        p = 0.0 if a[0] != b[0] else 1.0
    else:
        p = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
    return p < ALPHA, f"p = {p:.3g}"


def rank_by_score(laws: list[LawSummary]) -> list[Place]:
    """Lowest mean lap time + penalties first; neighbours compared on their laps (Welch)."""
    values = {s.letter: s.lap_values(lambda lap: lap.total_s) for s in laws if s.laps}
    order = sorted(values, key=lambda k: float(np.mean(values[k])))
    return _places(
        order,
        lambda k: Estimate.of(values[k]),
        lambda a, b: (values[a], values[b], ""),
        paired=False,
        better="faster",
    )


def rank_by_rating(laws: list[LawSummary]) -> list[Place]:
    """Highest mean overall rating first; neighbours compared on the drivers who rated both
    (paired)."""
    rated = {s.letter: s.ratings for s in laws if s.ratings}

    def overall(letter: str, drivers: Iterable[str] | None = None) -> list[float]:
        r = rated[letter]
        return [r[d]["overall"] for d in (r if drivers is None else drivers)]

    def pair(a: str, b: str) -> tuple[list[float], list[float], str]:
        both = sorted(set(rated[a]) & set(rated[b]))
        return overall(a, both), overall(b, both), f", {len(both)} drivers"

    order = sorted(rated, key=lambda k: -float(np.mean(overall(k))))
    return _places(
        order, lambda k: Estimate.of(overall(k)), pair, paired=True, better="rated higher"
    )


def _places(
    order: list[str],
    estimate: Callable[[str], Estimate],
    pair: Callable[[str, str], tuple[list[float], list[float], str]],
    paired: bool,
    better: str,
) -> list[Place]:
    """Each law's place, and whether the data separate it from the one ranked after it."""
    places = []
    for i, letter in enumerate(order):
        nxt = order[i + 1] if i + 1 < len(order) else None
        if nxt is None:
            places.append(Place(letter, estimate(letter), ""))
            continue
        a, b, note = pair(letter, nxt)
        separated, why = _compare(a, b, paired)
        verdict = f"{better} than {nxt}" if separated else f"not separated from {nxt}"
        places.append(Place(letter, estimate(letter), f"{verdict} ({why}{note})"))
    return places
