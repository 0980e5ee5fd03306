"""A campaign's laps and ratings per law, for the report's plots, and a mean with its 95 %
confidence interval. Which law is better is decided by driver: ``race/analysis.py``."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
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
