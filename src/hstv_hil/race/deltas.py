"""The running lap against the best and the last finished lap, as a racing HUD shows it:
the difference in elapsed time at the same distance along the lane (negative = ahead)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hstv_hil.race.timing import LapResult


@dataclass(frozen=True)
class ReferenceLap:
    lap_time_s: float
    total_s: float  # lap time + penalties: the study's score, which decides the best
    splits_s: tuple[float, ...]
    distance_m: np.ndarray | None  # elapsed time against distance (laps driven here only)
    elapsed_s: np.ndarray | None

    def at(self, distance_m: float) -> float | None:
        """Its elapsed time at that distance, if it was recorded that far."""
        d = self.distance_m
        if d is None or self.elapsed_s is None or d.size < 2 or not d[0] <= distance_m <= d[-1]:
            return None
        return float(np.interp(distance_m, d, self.elapsed_s))


class LapDeltas:
    def __init__(self) -> None:
        self.best: ReferenceLap | None = None  # the best finished lap (lap time + penalties)
        self.last: ReferenceLap | None = None
        self._d: list[float] = []
        self._t: list[float] = []

    def start_lap(self) -> None:
        self._d, self._t = [], []

    def sample(self, distance_m: float, elapsed_s: float) -> None:
        if not self._d or distance_m > self._d[-1]:  # the profile must be increasing
            self._d.append(distance_m)
            self._t.append(elapsed_s)

    def delta(self, ref: ReferenceLap | None, distance_m: float, elapsed_s: float) -> float | None:
        at = ref.at(distance_m) if ref is not None else None
        return None if at is None else elapsed_s - at

    def split_delta(self, ref: ReferenceLap | None, index: int, split_s: float) -> float | None:
        if ref is None or index >= len(ref.splits_s):
            return None
        return split_s - ref.splits_s[index]

    def lap_done(self, lap: LapResult, driven_here: bool = True) -> None:
        """A lap ended (or was read back from the campaign: no profile); DNFs set nothing."""
        if lap.finished:
            profile = (np.array(self._d), np.array(self._t)) if driven_here else (None, None)
            ref = ReferenceLap(lap.lap_time_s, lap.total_s, lap.splits_s, *profile)
            self.last = ref
            if self.best is None or ref.total_s < self.best.total_s:
                self.best = ref
        self.start_lap()
