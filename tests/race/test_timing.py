"""Timing and scoring against cases computed by hand: a vehicle driven straight along the
x axis at 6 m/s through gates at known distances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hstv_hil.race.measures import steering_reversals
from hstv_hil.race.timing import Footprint, LapTimer
from hstv_hil.scenarios.course import CourseConfig, Gate, Penalties, Segment, lay_out

SPEED = 6.0
FOOT = Footprint(length_m=6.0, width_m=3.0)  # half width 1.5


def straight_course(**extra: object) -> CourseConfig:
    table: dict[str, object] = dict(
        name="test",
        speed_kmh=21.6,
        lane_width_m=8.0,
        segments=(Segment(straight_m=100.0),),
        gates=(
            Gate(kind="start", at_m=20.0),
            Gate(kind="split", at_m=50.0),
            Gate(kind="gate", at_m=65.0, offset_m=5.0, width_m=2.0, name="aside"),  # 4..6 m
            Gate(kind="finish", at_m=80.0),
        ),
        cones=(
            (40.0, 1.0),  # inside the outline (|y| <= 1.5 + 0.15): hit
            (60.0, 1.80),  # 0.15 m clear of the outline: not hit
            (70.0, -1.60),  # 0.05 m into it: hit
            (90.0, 0.0),  # after the finish: not counted
            (10.0, 0.0),  # before the start: not counted
        ),
        penalties=Penalties(cone_s=2.0, gate_missed_s=10.0, off_course_s_per_s=1.0),
    )
    table.update(extra)
    return CourseConfig(**table)  # type: ignore[arg-type]


def drive(timer: LapTimer, y_of_x=lambda x: 0.0, x0: float = 3.0, x1: float = 97.0) -> list:
    events = []
    n = int((x1 - x0) / SPEED / 0.01)
    for i in range(n + 1):
        t = i * 0.01
        x = x0 + SPEED * t
        steer = 5.0 * math.sin(math.pi * t)
        events += timer.feed(t, x, y_of_x(x), 0.0, steer, 0.3, SPEED)
    return events


def test_straight_through_known_gates() -> None:
    timer = LapTimer(lay_out(straight_course()), FOOT)
    events = drive(timer)
    (lap,) = timer.laps
    # start at x = 20 m, t = 17/6 s; split at 50 m; finish at 80 m
    assert lap.finished
    assert lap.lap_time_s == pytest.approx(60.0 / SPEED, abs=1e-9)
    assert lap.splits_s == pytest.approx((30.0 / SPEED,), abs=1e-9)
    assert lap.cones_hit == 2
    assert lap.missed == ("aside",)
    assert lap.off_course_s == 0.0
    assert lap.penalty_s == pytest.approx(2 * 2.0 + 10.0)
    assert lap.total_s == pytest.approx(10.0 + 14.0)
    start = next(e for e in events if e.kind == "lap-start")
    assert start.t_s == pytest.approx(17.0 / SPEED, abs=1e-9)
    assert [e.kind for e in events].count("cone") == 2
    m = lap.measures
    assert m.mean_speed_kmh == pytest.approx(21.6)
    assert m.path_deviation_rms_m == pytest.approx(0.0) and m.path_deviation_max_m == 0.0
    assert m.lateral_accel_peak_m_s2 == pytest.approx(0.3)
    # 5 sin(pi t) deg: a reversal after every extreme (one a second), rate 5 pi cos(pi t)
    assert m.steering_reversals_per_min == pytest.approx(60.0, rel=0.03)
    assert m.steering_rate_rms_deg_s == pytest.approx(5 * math.pi / math.sqrt(2), rel=1e-3)


def test_time_off_the_course_and_path_deviation() -> None:
    """3 m left of the centre from x = 30 to 42 m: 1.5 m half width reaches 4.5 m > 4 m
    (the lane's half width) for 12 m at 6 m/s = 2 s."""
    timer = LapTimer(lay_out(straight_course(cones=())), FOOT)
    drive(timer, y_of_x=lambda x: 3.0 if 30.0 <= x < 42.0 else 0.0)
    (lap,) = timer.laps
    assert lap.off_course_s == pytest.approx(2.0, abs=0.011)
    assert lap.penalty_s == pytest.approx(10.0 + lap.off_course_s)  # + the gate aside
    assert lap.measures.path_deviation_max_m == pytest.approx(3.0)
    assert lap.measures.path_deviation_rms_m == pytest.approx(math.sqrt(9 * 2 / 10), rel=0.01)


def test_missed_start_and_finish_still_time_the_lap() -> None:
    """Passing beside the start and finish gates times the lap and counts both as missed."""
    timer = LapTimer(lay_out(straight_course(cones=(), lane_width_m=20.0)), FOOT)
    timer_width = 20.0 / 2  # the gates take the lane's width: make the vehicle pass outside
    drive(timer, y_of_x=lambda x: 0.0 if 25.0 < x < 75.0 else timer_width + 1.0)
    (lap,) = timer.laps
    assert lap.lap_time_s == pytest.approx(10.0, abs=1e-9)
    assert set(lap.missed) == {"start", "finish", "aside"}


def test_dnf_after_the_time_limit() -> None:
    timer = LapTimer(lay_out(straight_course(time_limit_s=5.0)), FOOT)
    events = drive(timer)
    (lap,) = timer.laps
    assert not lap.finished and [e.kind for e in events].count("dnf") == 1
    assert lap.lap_time_s == pytest.approx(5.0, abs=0.011)


def test_closed_course_laps_follow_each_other() -> None:
    """A 100 m circle (r = 100 / 2 pi) driven at 6 m/s: laps of 100/6 s from the first pass
    of the start-finish gate; a split half way."""
    r = 100.0 / (2 * math.pi)
    course = lay_out(
        CourseConfig(
            name="ring",
            closed=True,
            segments=(Segment(arc_radius_m=r, angle_deg=360.0),),
            gates=(Gate(kind="start-finish", at_m=10.0), Gate(kind="split", at_m=60.0)),
        )
    )
    timer = LapTimer(course, FOOT)
    w = SPEED / r
    for i in range(int(3.5 * 100 / SPEED / 0.01)):
        t = i * 0.01
        timer.feed(t, r * math.sin(w * t), r * (1 - math.cos(w * t)), w * t)
    assert len(timer.laps) == 3
    for lap in timer.laps:
        # the lane is a polygon of 0.25 m chords: its length is short of 2 pi r by 1e-5
        assert lap.lap_time_s == pytest.approx(100.0 / SPEED, rel=1e-4)
        assert lap.splits_s == pytest.approx((50.0 / SPEED,), rel=1e-3)
        assert lap.gates_missed == 0 and lap.off_course_s == 0.0


def test_reversals_need_the_gap() -> None:
    t = np.linspace(0, 10, 1001)
    assert steering_reversals(0.4 * np.sin(np.pi * t)) == 0  # below the 1 deg gap
    assert steering_reversals(np.zeros(5)) == 0
    assert steering_reversals(np.array([0.0, 2.0, 0.0, 2.0])) == 2


def test_the_best_lap_is_the_best_score_with_its_penalties() -> None:
    """20 s with 5 s of penalties (25) against a clean 22 s: the clean lap is the best, as
    the study scores it, whichever was faster to the line."""
    import dataclasses

    from hstv_hil.race.deltas import LapDeltas
    from tests.race.test_campaign import lap

    d = LapDeltas()
    d.lap_done(dataclasses.replace(lap(1, 20.0), penalty_s=5.0))
    d.lap_done(dataclasses.replace(lap(2, 22.0), penalty_s=0.0))
    assert d.best is not None and d.best.total_s == 22.0 and d.best.lap_time_s == 22.0
    assert d.last is d.best
