"""The HUD in the window: every kind of penalty as it happens, the track-limits warning, the
deltas to the best and the last lap against kinematics, and the start countdown.

The race director is fed telemetry rows of a path chosen to do each thing (the LapTimer and
the director are the real ones; only the plant is left out, so each event's time is known)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from hstv_hil.gui.race import RaceSetup
from hstv_hil.gui.window import MainWindow
from hstv_hil.race.runner import course_start
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.course import course_from_text
from tests.gui.conftest import WindowFactory

# a 6 m lane, 200 m straight along +x: start at 10 m, gate g1 at 60 m, a split at 100 m, a
# cone on the centre line at 130 m, finish at 190 m
COURSE = """
name = "hud-test"
gear = "3"
speed_kmh = 25.0
lane_width_m = 6.0
segments = [{ straight_m = 220.0 }]
cones = [[130.0, 0.0]]
gates = [
  { kind = "start", at_m = 10.0 },
  { kind = "gate", at_m = 60.0, name = "g1" },
  { kind = "split", at_m = 100.0, name = "S1" },
  { kind = "finish", at_m = 190.0 },
]
"""
DT = 0.01


def rows(xs: np.ndarray, ys: np.ndarray, speed: float) -> np.ndarray:
    """Telemetry ticks along (x, y), heading +x, from tick 0 (a reset before each lap)."""
    out = np.zeros((xs.size, len(COLUMN)))
    out[:, COLUMN["tick"]] = np.arange(xs.size)
    out[:, COLUMN["t_s"]] = np.arange(xs.size) * DT
    out[:, COLUMN["x_m"]], out[:, COLUMN["y_m"]] = xs, ys
    out[:, COLUMN["vx_m_s"]] = out[:, COLUMN["speed_m_s"]] = speed
    return out


def lap_rows(speed: float, swerve: bool) -> np.ndarray:
    """0 .. 200 m at a constant speed; with ``swerve``: 5 m left of the centre (outside the
    lane: off the course, g1 missed) from 50 to 70 m."""
    xs = np.arange(0.0, 200.0, speed * DT)
    ys = np.where((xs > 50.0) & (xs < 70.0), 5.0, 0.0) if swerve else np.zeros_like(xs)
    return rows(xs, ys, speed)


def open_race_window(make: WindowFactory, **settings_values: object) -> MainWindow:
    course = course_from_text(COURSE, "hud-test")
    return make(settings_values, race=RaceSetup(course), initial=course_start(course))


@pytest.fixture
def race_window(lockstep_window: WindowFactory) -> Iterator[MainWindow]:
    w = open_race_window(lockstep_window)
    yield w
    w.close()


class Feeder:
    """A lap's rows to the race director, on up to a position each time (as frames would)."""

    def __init__(self, window: MainWindow, lap: np.ndarray) -> None:
        self.window, self.lap, self.done = window, lap, 0

    def to(self, x_m: float) -> None:
        assert self.window.race is not None
        upto = int(np.searchsorted(self.lap[:, COLUMN["x_m"]], x_m, side="right"))
        self.window.race.feed(self.lap[self.done : upto])
        self.done = max(self.done, upto)


def hud(window: MainWindow) -> list[str]:
    return window.hud.state.texts()


def test_every_penalty_kind_shows_as_it_happens(race_window: MainWindow) -> None:
    w = race_window
    lap = Feeder(w, lap_rows(8.0, swerve=True))
    lap.to(40.0)
    assert "cones 0" in hud(w) and "gates missed 0" in hud(w) and "TRACK LIMITS" not in hud(w)
    lap.to(55.0)  # beyond the left edge: the warning and the event, live
    assert "TRACK LIMITS" in hud(w) and "off course +1 s per s" in hud(w)
    assert w.hud.state.off_course_s > 0
    lap.to(62.0)  # past g1 outside its posts
    assert "missed g1 +10 s" in hud(w) and "gates missed 1" in hud(w)
    lap.to(80.0)  # back in the lane
    assert "TRACK LIMITS" not in hud(w)
    off_s = w.hud.state.off_course_s
    assert off_s == pytest.approx(w.race.timer.off_course_s_this_lap)  # type: ignore[union-attr]
    assert f"off course {off_s:.1f} s" in hud(w)
    lap.to(131.0)  # through the cone
    assert "cone hit +2 s" in hud(w) and "cones 1" in hud(w)
    penalty = 2.0 + 10.0 + 1.0 * off_s
    assert f"penalty +{penalty:.1f} s" in hud(w)
    assert w.driver_view.fallen.keys() == {0}  # and the cone falls in the view
    # the notices fade out after NOTICE_S of simulated time, the totals stay
    lap.to(131.0 + 8.0 * 4.5)
    assert "cone hit +2 s" not in hud(w) and "cones 1" in hud(w)


def test_deltas_to_best_and_last_lap_match_kinematics(race_window: MainWindow) -> None:
    w = race_window
    assert w.race is not None
    for speed in (8.0, 10.0):  # lap 1 slow, lap 2 faster: best = lap 2, last = lap 2
        w.race.feed(lap_rows(speed, swerve=False))
    best, last = w.race.deltas.best, w.race.deltas.last
    assert best is last and best is not None
    assert best.lap_time_s == pytest.approx(180.0 / 10.0, abs=DT)  # start 10 m, finish 190 m
    lap3 = Feeder(w, lap_rows(9.0, swerve=False))
    lap3.to(80.0)  # 70 m into the lap
    state = w.hud.state
    d = state.lap_time_s * 9.0  # type: ignore[operator]
    assert d == pytest.approx(w.race.timer.lap_distance_m, abs=1e-6)
    # best and last are lap 2 at 10 m/s: at the same distance it had taken d / 10
    assert state.delta_best_s == pytest.approx(d / 9.0 - d / 10.0, abs=2e-3)
    assert state.delta_last_s == pytest.approx(d / 9.0 - d / 10.0, abs=2e-3)
    lap3.to(101.0)  # the split at 90 m into the lap, against the best's
    assert state is not w.hud.state
    (split,) = w.hud.state.splits
    assert split == f"S1 {90 / 9:.2f}  +{90 / 9 - 90 / 10:.2f}"
    assert split in hud(w)  # also as a notice, while the split is fresh
    laps = [w.race.panel.laps.item(i).text() for i in range(w.race.panel.laps.count())]
    assert [lap.split(":")[0] for lap in laps] == ["lap 1", "lap 2"], laps
    assert w.hud.state.lap == "lap 3"


def test_countdown_then_go_on_the_windows_clock(race_window: MainWindow) -> None:
    w, now = race_window, [100.0]
    w.clock = lambda: now[0]
    w.start()
    w.redraw()
    assert not w.session.running and w.hud.state.countdown == "3"
    now[0] += 1.5
    w.redraw()
    assert not w.session.running and w.hud.state.countdown == "2"
    now[0] += 1.6  # 3.1 s after F5
    w.redraw()
    assert w.session.running and w.hud.state.countdown == "GO"
    now[0] += 1.0
    w.redraw()
    assert w.hud.state.countdown is None


def test_standing_start_from_rest(qtbot: object, lockstep_window: WindowFactory) -> None:
    w = open_race_window(lockstep_window, standing_start=True, countdown_s=0)
    w.start()
    qtbot.waitUntil(lambda: w.session.seq > 5, timeout=30_000)  # type: ignore[attr-defined]
    rows = w.session.read_since(0).rows
    # the reset to the start is taken at the loop's first tick: the lap from there
    first = rows[np.flatnonzero(rows[:, COLUMN["tick"]] == 0)[-1]]
    assert abs(first[COLUMN["vx_m_s"]]) < 0.05 and first[COLUMN["x_m"]] == pytest.approx(0.0)
    w.close()


def test_after_a_reset_the_old_notices_do_not_come_back(race_window: MainWindow) -> None:
    """A cone at 130 m (t ~16 s), then the driver restarts (the ticks and simulated time
    start again from 0): the notice keeps its age and fades, and when the new run's time
    passes the old one's nothing of it shows again; nor does the trail join the two runs."""
    w = race_window
    first = Feeder(w, lap_rows(8.0, swerve=False))
    first.to(131.0)
    assert "cone hit +2 s" in hud(w)
    again = Feeder(w, lap_rows(8.0, swerve=False))  # from tick 0: a reset
    again.to(20.0)
    assert "cone hit +2 s" in hud(w)  # 1.2 s on: still fresh on its own clock
    again.to(60.0)  # 6 s after the cone: faded
    assert "cone hit +2 s" not in hud(w)
    again.to(125.0)  # the new run's time passes the old cone's (before its own cone)
    assert "cone hit +2 s" not in hud(w)
    w._append(first.lap[:50])
    w._append(again.lap[:10])  # the tick goes back: the trail starts again
    assert w._n == 10 and w._buf[0, COLUMN["tick"]] == 0.0


@pytest.mark.parametrize("size", [(1024, 700), (1920, 1080)])
def test_no_two_hud_boxes_overlap(race_window: MainWindow, size: tuple[int, int]) -> None:
    """A lap with penalties and fresh notices, the drive box and the biggest banner, painted
    at both window sizes: every box the HUD drew, pairwise apart."""
    w = race_window
    w.resize(*size)
    lap = Feeder(w, lap_rows(8.0, swerve=True))
    lap.to(131.0)  # off course, g1 missed, the cone: every kind of penalty fresh
    assert w.race is not None
    w.race.countdown = "F5 to start"
    w.notify("4 refused at 30 km/h: the engine would over-rev")  # the gear-refusal bar too
    w.race.feed(lap.lap[lap.done : lap.done + 1])
    w.hud.grab()  # paints
    boxes = w.hud.boxes
    assert {"lap", "penalties", "drive", "banner F5 to start", "notice 0"} <= set(boxes), boxes
    names = sorted(boxes)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not boxes[a].intersects(boxes[b]), (size, a, boxes[a], b, boxes[b])


def test_the_drive_box_cues_a_shift() -> None:
    from hstv_hil.gui.hud import HudState

    near_rated = HudState(speed_kmh=41.6, gear="2", engine_rpm=2500.0, rpm_full=2600.0)
    assert near_rated.drive() == ["42 km/h", "gear 2", "2500 rpm"]  # the cue is the director's
    cued = HudState(speed_kmh=41.6, gear="2", engine_rpm=2500.0, rpm_full=2600.0, shift="UP")
    assert cued.drive()[-1] == "shift up" and "shift up" in cued.texts()


def test_the_director_cues_a_shift_from_the_engine_speed(race_window: MainWindow) -> None:
    """hstv-18t: rated 2600 rpm, the clutch fully engaged from 1300 rpm, 4 forward gears."""
    from hstv_hil.model.params import RPM

    w = race_window
    assert w.race is not None
    for gear, rpm, cue in ((2, 2500.0, "UP"), (4, 2500.0, ""), (3, 1200.0, "DOWN"),
                           (1, 1200.0, ""), (2, 1800.0, "")):  # fmt: skip
        row = np.zeros((1, len(COLUMN)))
        row[0, COLUMN["gear"]], row[0, COLUMN["engine_rad_s"]] = gear, rpm * RPM
        row[0, COLUMN["speed_m_s"]] = 10.0
        w.race.feed(row)
        state = w.race.hud_state()
        assert (state.shift, state.gear, round(state.engine_rpm)) == (cue, str(gear), rpm)
        assert state.speed_kmh == pytest.approx(36.0)
