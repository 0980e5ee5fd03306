"""Lap timing and scoring, fed tick by tick (headless runner and GUI alike).

Rules (docs/races.md):

- A gate is *reached* when the vehicle's centre passes the gate's distance along the lane;
  it is *passed* if the centre is then between its posts (else *missed*). The time is
  interpolated between the two ticks either side, so it does not depend on the tick.
- A lap runs from the start (or start-finish) gate to the finish (or next start-finish) gate;
  splits are taken at ``split`` gates. A lap still open after the course's time limit is a
  DNF (did not finish).
- A cone is hit when it touches the vehicle's outline (length x width over the tracks,
  inflated by the cone's radius); each cone counts once a lap.
- Off the course: any corner of the outline beyond a lane edge; the time is summed, and an
  ``off-course`` event marks each time the hull leaves the lane during a lap.
- penalty = cones x cone_s + gates missed x gate_missed_s + time off x off_course_s_per_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hstv_hil.model.params import VehicleParams
from hstv_hil.race.measures import HandlingMeasures, handling_measures
from hstv_hil.scenarios.course import Course

FloatArray = npt.NDArray[np.float64]
PATH_DECIMATION = 10  # a lap's path is kept every 10th tick (0.1 s)


@dataclass(frozen=True)
class Footprint:
    length_m: float
    width_m: float

    @classmethod
    def of(cls, vehicle: VehicleParams) -> Footprint:
        return cls(vehicle.body.hull_length_m, vehicle.body.overall_width_m)


@dataclass(frozen=True)
class LapResult:
    lap: int  # 1, 2, ... within the stint
    finished: bool
    lap_time_s: float  # to the finish; a DNF is given the course's time limit
    splits_s: tuple[float, ...]  # from the lap's start
    cones_hit: int
    gates_missed: int
    missed: tuple[str, ...]  # names of the gates missed
    off_course_s: float
    penalty_s: float
    measures: HandlingMeasures
    path_x_m: tuple[float, ...]  # every PATH_DECIMATION ticks
    path_y_m: tuple[float, ...]
    restarted: bool = False  # not finished because the driver chose to restart (confirmed)

    @property
    def total_s(self) -> float:
        """Lap time + penalties: the score (lower is better)."""
        return self.lap_time_s + self.penalty_s


@dataclass(frozen=True)
class TimingEvent:
    kind: str  # lap-start, split, gate-missed, cone, off-course, lap, dnf
    t_s: float
    text: str
    lap: LapResult | None = None
    gate: str = ""  # the gate's name (split, gate-missed)


@dataclass
class _Lap:
    number: int
    start_s: float
    start_m: float = 0.0  # where along the lane (unwrapped) it started
    splits: list[float] = field(default_factory=list)
    missed: list[str] = field(default_factory=list)
    cones: set[int] = field(default_factory=set)
    off_s: float = 0.0
    rows: list[tuple[float, ...]] = field(default_factory=list)  # t, x, y, d, steer, ay, v


class LapTimer:
    """Feed it every tick's pose; it reports gates, cones, laps as they happen."""

    def __init__(self, course: Course, footprint: Footprint) -> None:
        self.course = course
        self.footprint = footprint
        self.laps: list[LapResult] = []
        self._index: int | None = None
        self._progress = 0.0  # distance along the lane, unwrapped over laps
        self._prev: tuple[float, float] | None = None  # t, lateral offset
        self._lap: _Lap | None = None
        self._laps_started = 0
        self.off_course_now = False  # the hull beyond a lane edge at the last tick
        # where each gate is next reached (unwrapped distance)
        self._next_at = [g.at_m for g in course.gates]

    @property
    def lap_running(self) -> bool:
        return self._lap is not None

    def lap_time(self, t_s: float) -> float:
        return t_s - self._lap.start_s if self._lap is not None else 0.0

    @property
    def lap_distance_m(self) -> float:
        """How far along the lane the running lap has come (0 with none running)."""
        return self._progress - self._lap.start_m if self._lap is not None else 0.0

    @property
    def missed_this_lap(self) -> tuple[str, ...]:
        return tuple(self._lap.missed) if self._lap is not None else ()

    @property
    def off_course_s_this_lap(self) -> float:
        return self._lap.off_s if self._lap is not None else 0.0

    @property
    def penalty_s_this_lap(self) -> float:
        return self._penalty(self._lap) if self._lap is not None else 0.0

    def _penalty(self, lap: _Lap) -> float:
        pen = self.course.config.penalties
        return (
            len(lap.cones) * pen.cone_s
            + len(lap.missed) * pen.gate_missed_s
            + lap.off_s * pen.off_course_s_per_s
        )

    @property
    def cones_this_lap(self) -> set[int]:
        """Indices of the cones hit in the running lap."""
        return set(self._lap.cones) if self._lap is not None else set()

    def feed(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        heading_rad: float,
        steering_deg: float = 0.0,
        lateral_accel_m_s2: float = 0.0,
        speed_m_s: float = 0.0,
    ) -> list[TimingEvent]:
        course = self.course
        index, station, lateral = course.locate(x_m, y_m, self._index)
        progress = self._unwrap(station)
        events: list[TimingEvent] = []
        if self._prev is not None and progress > self._progress:
            events += self._gates(self._progress, progress, self._prev, (t_s, lateral))
        lap = self._lap
        if lap is None:
            self.off_course_now = False
        else:
            dt = t_s - self._prev[0] if self._prev is not None else 0.0
            off = self._off_course(index, lateral, heading_rad)
            if off:
                lap.off_s += dt
                if not self.off_course_now:
                    events.append(TimingEvent("off-course", t_s, "off the course"))
            self.off_course_now = off
            events += self._cones(lap, t_s, x_m, y_m, heading_rad)
            lap.rows.append((t_s, x_m, y_m, lateral, steering_deg, lateral_accel_m_s2, speed_m_s))
            if t_s - lap.start_s > course.config.time_limit_s:
                result = self._close(lap, t_s, finished=False)
                events.append(TimingEvent("dnf", t_s, f"lap {lap.number}: time limit", result))
        self._index, self._progress, self._prev = index, progress, (t_s, lateral)
        return events

    def abandon(self, t_s: float) -> LapResult:
        """End the lap as a DNF (the vehicle never finished it, or never started it)."""
        if self._lap is None:
            self._laps_started += 1
            self._lap = _Lap(self._laps_started, t_s)
        return self._close(self._lap, t_s, finished=False)

    def _unwrap(self, station: float) -> float:
        if self._index is None:
            return station
        length = self.course.length_m
        step = station - (self._progress % length if self.course.closed else self._progress)
        if self.course.closed:
            step = math.remainder(step, length)
        return self._progress + step

    def _gates(
        self, p0: float, p1: float, prev: tuple[float, float], now: tuple[float, float]
    ) -> list[TimingEvent]:
        events: list[TimingEvent] = []
        for i, gate in enumerate(self.course.gates):
            at = self._next_at[i]
            if not p0 < at <= p1:
                continue
            self._next_at[i] = at + self.course.length_m if self.course.closed else math.inf
            f = (at - p0) / (p1 - p0)
            t = prev[0] + f * (now[0] - prev[0])
            lateral = prev[1] + f * (now[1] - prev[1])
            passed = abs(lateral - gate.offset_m) <= gate.half_width_m
            lap, ended = self._lap, False
            if lap is not None and not passed:
                lap.missed.append(gate.name)
            if lap is not None and gate.kind in ("finish", "start-finish"):
                result = self._close(lap, t, finished=True)
                text = f"lap {lap.number}: {result.lap_time_s:.2f} s"
                events.append(TimingEvent("lap", t, text, result))
                ended = True
            if gate.kind in ("start", "start-finish") and self._lap is None:
                self._laps_started += 1
                self._lap = _Lap(self._laps_started, t, at)
                if not passed and not ended:
                    self._lap.missed.append(gate.name)
                events.append(TimingEvent("lap-start", t, f"lap {self._laps_started}"))
            elif gate.kind == "split" and lap is not None:
                lap.splits.append(t - lap.start_s)
                text = f"{gate.name}: {t - lap.start_s:.2f} s"
                events.append(TimingEvent("split", t, text, gate=gate.name))
            if not passed and (lap is not None or self._lap is not None):
                events.append(TimingEvent("gate-missed", t, f"missed {gate.name}", gate=gate.name))
        return events

    def _off_course(self, index: int, lateral: float, heading_rad: float) -> bool:
        rel = heading_rad - self.course.heading_rad[index]
        fp = self.footprint
        reach = 0.5 * fp.length_m * abs(math.sin(rel)) + 0.5 * fp.width_m * abs(math.cos(rel))
        return abs(lateral) + reach > float(self.course.half_width_m[index])

    def _cones(self, lap: _Lap, t: float, x: float, y: float, heading: float) -> list[TimingEvent]:
        cones = self.course.cones
        if cones.shape[0] == 0:
            return []
        c, s = math.cos(heading), math.sin(heading)
        dx, dy = cones[:, 0] - x, cones[:, 1] - y
        r = self.course.config.cone_radius_m
        inside = (np.abs(c * dx + s * dy) <= 0.5 * self.footprint.length_m + r) & (
            np.abs(-s * dx + c * dy) <= 0.5 * self.footprint.width_m + r
        )
        new = set(np.flatnonzero(inside).tolist()) - lap.cones
        lap.cones |= new
        return [
            TimingEvent("cone", t, f"cone hit at ({cones[k, 0]:.0f}, {cones[k, 1]:.0f}) m")
            for k in sorted(new)
        ]

    def _close(self, lap: _Lap, t_end: float, finished: bool) -> LapResult:
        rows = np.array(lap.rows, dtype=float).reshape(-1, 7)
        penalty = self._penalty(lap)
        result = LapResult(
            lap=lap.number,
            finished=finished,
            lap_time_s=t_end - lap.start_s if finished else self.course.config.time_limit_s,
            splits_s=tuple(lap.splits),
            cones_hit=len(lap.cones),
            gates_missed=len(lap.missed),
            missed=tuple(lap.missed),
            off_course_s=lap.off_s,
            penalty_s=penalty,
            measures=handling_measures(rows[:, 0], rows[:, 3], rows[:, 4], rows[:, 5], rows[:, 6]),
            path_x_m=tuple(rows[::PATH_DECIMATION, 1].round(3).tolist()),
            path_y_m=tuple(rows[::PATH_DECIMATION, 2].round(3).tolist()),
        )
        self.laps.append(result)
        self._lap = None
        return result
