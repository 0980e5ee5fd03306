"""Racing in the window: a campaign's stints driven, rated and stored; a restart is a DNF;
the window times a replayed lap exactly as the headless runner does."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import astuple
from pathlib import Path

import pytest
from PySide6 import QtCore, QtWidgets

from hstv_hil.cli import main
from hstv_hil.control.controller import load_controller
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.gui.race import RaceSetup
from hstv_hil.gui.window import MainWindow
from hstv_hil.model.params import VehicleParams
from hstv_hil.race.campaign import Campaign, Rating
from hstv_hil.race.driver import AutoDriverConfig
from hstv_hil.race.runner import auto_timeline, course_start, run_stint
from hstv_hil.scenarios.course import load_course
from tests.gui.conftest import WindowFactory

STRAIGHT = """
name = "straight"
gear = "3"
speed_kmh = 25.0
lane_width_m = 10.0
segments = [{ straight_m = 120.0 }]
gates = [{ kind = "start", at_m = 10.0 }, { kind = "finish", at_m = 50.0 }]
"""
LAWS = [SteeringLaw(name="linear"), SteeringLaw(name="hard-link", hard_link_h_at_lock=0.8)]


def campaign_window_for(
    qtbot: object,
    vehicle: VehicleParams,
    tmp_path: Path,
    *,
    course_text: str,
    laps: int,
    driver: str,
    practice: bool = False,
    **window: object,
) -> tuple[MainWindow, Campaign, Path]:
    course_file = tmp_path / "course.toml"
    course_file.write_text(course_text)
    path = tmp_path / "c.sqlite"
    campaign = Campaign.create(
        path, course=str(course_file), laws=LAWS, laps=laps, seed=4, practice=practice
    )
    course = load_course(str(course_file))
    config, cal = load_controller("paper")
    settings = QtCore.QSettings(str(tmp_path / "gui.ini"), QtCore.QSettings.Format.IniFormat)
    settings.setValue("countdown_s", 0)  # F5 starts at once (the countdown: test_hud.py)
    w = MainWindow(
        vehicle,
        config,
        cal,
        race=RaceSetup(course, campaign, driver),
        initial=course_start(course),
        settings=settings,
        **window,  # type: ignore[arg-type]
    )
    qtbot.addWidget(w)  # type: ignore[attr-defined]
    w.show()
    return w, campaign, path


@pytest.fixture
def campaign_window(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> Iterator[tuple[MainWindow, Path]]:
    """Lock-step, in this process: deterministic and as fast as the machine goes."""
    w, campaign, path = campaign_window_for(
        qtbot,
        vehicle,
        tmp_path,
        course_text=STRAIGHT,
        laps=2,
        driver="anna",
        realtime=False,
        own_process=False,
    )
    yield w, path
    w.close()
    campaign.close()


def rate(window: MainWindow, scores: tuple[int, int, int], comment: str) -> None:
    dialog = window.race.dialog  # type: ignore[union-attr]
    assert dialog is not None and dialog.isVisible()
    for box, value in zip(dialog.scores.values(), scores, strict=True):
        box.set_value(value)
    dialog.comment.setPlainText(comment)
    dialog.accept()


def test_campaign_stints_driven_rated_and_stored(
    qtbot: object, campaign_window: tuple[MainWindow, Path]
) -> None:
    window, path = campaign_window
    race = window.race
    assert race is not None
    order = Campaign.open(path).order("anna")
    assert not any(a.isVisible() for a in window._law_actions)  # blind
    for n, letter in enumerate(order):
        assert f"law {letter}" in window.windowTitle()
        assert window.law == Campaign.open(path).laws[letter]
        window.start()
        qtbot.waitUntil(lambda: race.dialog is not None, timeout=60_000)  # type: ignore[attr-defined]
        assert window.session.paused
        with Campaign.open(path) as c:  # committed before the driver rates
            (stint,) = [s for s in c.stints("anna") if s.letter == letter]
            assert [lap.lap for lap in stint.laps] == [1, 2] and stint.rating is None
            for lap in stint.laps:  # 40 m between the gates, driven straight
                v = lap.measures.mean_speed_kmh / 3.6
                assert lap.finished and lap.lap_time_s * v == pytest.approx(40.0, rel=0.01)
        rate(window, (8 - n, 7, 6), f"stint {n + 1}")
    qtbot.waitUntil(lambda: race.finished, timeout=10_000)  # type: ignore[attr-defined]
    with Campaign.open(path) as c:
        stints = c.stints("anna")
        assert [s.letter for s in stints] == order
        assert [s.rating for s in stints] == [
            Rating(8, 7, 6, "stint 1"),
            Rating(7, 7, 6, "stint 2"),
        ]
        assert c.next_stint("anna") is None


#: Braked from the start, the vehicle passes the start gate at 2 m and stops ~4 m later:
#: its lap runs until the driver restarts, whatever the machine's speed.
STOPS_SHORT = STRAIGHT.replace("at_m = 10.0 }", "at_m = 2.0 }") + "time_limit_s = 3000.0\n"


def test_blind_stints_hide_what_tells_the_laws_apart(
    campaign_window: tuple[MainWindow, Path],
) -> None:
    w, _ = campaign_window
    assert w.blind
    for key in ("h", "pressure", "curvature"):
        assert w.instruments.values[key].isHidden() and w.instruments.names[key].isHidden()
    for key in ("speed", "gear", "mode", "link"):  # what a driver needs stays
        assert not w.instruments.values[key].isHidden()
    assert not w.view.required.isVisible() and w.view.legend.getLabel(w.view.required) is None
    assert w.view.actual.isVisible()
    w.set_blind(False)  # the engineer's window
    assert not w.instruments.values["curvature"].isHidden() and w.view.required.isVisible()


def test_restart_in_the_middle_of_a_lap_is_a_dnf(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> None:
    """Lock-step and deterministic: the lap cannot end by itself (the vehicle is braked to a
    stop inside it, far from the time limit), so only the restart ends it, as a DNF."""
    window, campaign, path = campaign_window_for(
        qtbot,
        vehicle,
        tmp_path,
        course_text=STOPS_SHORT,
        laps=2,
        driver="anna",
        realtime=False,
        own_process=False,
    )
    race = window.race
    assert race is not None
    window.brake.setValue(100)
    window.start()
    qtbot.waitUntil(lambda: race.timer.lap_running, timeout=30_000)  # type: ignore[attr-defined]
    window.reset()
    qtbot.waitUntil(lambda: race.lap_number == 2, timeout=30_000)  # type: ignore[attr-defined]
    with Campaign.open(path) as c:
        (stint,) = c.stints("anna")
        assert [lap.finished for lap in stint.laps] == [False]
    window.close()
    campaign.close()


def test_window_times_a_replayed_lap_as_the_headless_runner(
    qtbot: object, vehicle: VehicleParams, lockstep_window: WindowFactory
) -> None:
    course = load_course("slalom")
    config, cal = load_controller("paper")
    quiet = AutoDriverConfig(steering_noise_deg=0.0)
    (headless,) = run_stint(vehicle, config, cal, config.law, course, 1, quiet)
    script = auto_timeline(vehicle, config, cal, course, quiet, 36.0)
    w = lockstep_window(race=RaceSetup(course), initial=course_start(course), script=script)
    w.start()
    assert w.race is not None
    qtbot.waitUntil(lambda: len(w.race.timer.laps) == 1, timeout=60_000)  # type: ignore[attr-defined, union-attr]
    (lap,) = w.race.timer.laps
    assert lap.lap_time_s == pytest.approx(headless.lap_time_s, abs=1e-9)
    assert astuple(lap.measures) == pytest.approx(astuple(headless.measures), rel=1e-9)
    assert w.race.panel.laps.count() == 1
    w.close()


def test_gui_course_screenshot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "race.png"
    argv = [
        "gui",
        "--course",
        "double-lane-change",
        "--drive",
        "auto",
        "--seconds",
        "8",
        "--screenshot",
        str(png),
    ]
    assert main(argv) == 0
    assert png.stat().st_size > 20_000 and "800 ticks" in capsys.readouterr().out


def test_campaign_with_the_loop_in_its_own_process_in_real_time(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> None:
    """What a driver runs: the Session in a child process, paced on the wall clock; the law
    of each stint goes to the child as a whole SteeringLaw (with its parameters)."""
    w, campaign, path = campaign_window_for(
        qtbot,
        vehicle,
        tmp_path,
        course_text=STRAIGHT.replace("at_m = 50.0", "at_m = 25.0"),
        laps=1,
        driver="ben",
    )
    race = w.race
    assert race is not None
    try:
        # the waits are bounds for a busy machine (a child process starts, a lap is driven
        # in real time), not the test's timing: it failed once beside a full suite at 30 s
        for n in range(2):
            w.start()  # each stint on F5 (countdown 0 here)
            qtbot.waitUntil(lambda: race.dialog is not None, timeout=120_000)  # type: ignore[attr-defined]
            rate(w, (5, 5 + n, 5), "")
        qtbot.waitUntil(lambda: race.finished, timeout=60_000)  # type: ignore[attr-defined]
        assert w.session.wait_finished(30)  # the loop's process stopped after the last stint
    finally:
        w.close()
        campaign.close()
    with Campaign.open(path) as c:
        stints = c.stints("ben")
        assert [len(s.laps) for s in stints] == [1, 1] and all(s.rating for s in stints)
        for s in stints:  # 15 m between the gates in real time
            lap = s.laps[0]
            v = lap.measures.mean_speed_kmh / 3.6
            assert lap.finished and lap.lap_time_s * v == pytest.approx(15.0, rel=0.02)


def test_rating_later_stops_timing_and_reopening_asks_again(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> None:
    w, campaign, path = campaign_window_for(
        qtbot,
        vehicle,
        tmp_path,
        course_text=STRAIGHT,
        laps=1,
        driver="anna",
        realtime=False,
        own_process=False,
    )
    race = w.race
    assert race is not None
    w.start()
    qtbot.waitUntil(lambda: race.dialog is not None, timeout=60_000)  # type: ignore[attr-defined]
    race.dialog.reject()  # type: ignore[union-attr]
    assert race.finished
    w.session.resume()
    qtbot.wait(500)  # type: ignore[attr-defined]
    w.close()
    campaign.close()
    with Campaign.open(path) as c:
        (stint,) = c.stints("anna")
        assert len(stint.laps) == 1 and stint.rating is None  # nothing more recorded
        assert c.next_stint("anna") == (stint.letter, 2)  # the rating is still wanted


def test_campaign_refuses_a_real_ecus_own_law(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "gui",
        "--campaign",
        str(tmp_path / "c.sqlite"),
        "--course",
        "slalom",
        "--laws",
        "linear",
        "--controller",
        "can",
        "--interface",
        "virtual",
        "--channel",
        "x",
    ]
    assert main(argv) == 2
    assert "steers with its own law" in capsys.readouterr().err
    assert not (tmp_path / "c.sqlite").exists()


@pytest.mark.parametrize("drive", ["auto", "s-manoeuvre-steering"])
def test_a_replay_never_writes_into_a_campaign(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], drive: str
) -> None:
    """A scripted drive would be stored as the person's laps (and, for the automatic
    driver's replay, computed with another law than the stint's): refused before the
    campaign is opened, so neither a new nor an existing file is touched."""
    path = tmp_path / "c.sqlite"
    new = ["gui", "--campaign", str(path), "--course", "slalom", "--laws", "linear,hard-link"]
    assert main([*new, "--driver", "anna", "--drive", drive, "--screenshot", "x.png"]) == 2
    err = capsys.readouterr().err
    assert "a scripted drive would go into the campaign" in err and len(err.splitlines()) == 1
    assert not path.exists()
    Campaign.create(path, course="slalom", laws=[SteeringLaw(name="linear")], laps=1).close()
    before = path.read_bytes()
    argv = ["gui", "--campaign", str(path), "--driver", "anna", "--drive", drive]
    assert main([*argv, "--screenshot", str(tmp_path / "y.png")]) == 2
    assert path.read_bytes() == before


def test_the_rating_dialog_starts_empty_and_saves_only_complete_ratings(qtbot: object) -> None:
    from hstv_hil.gui.race import RatingDialog

    dialog = RatingDialog("B")
    qtbot.addWidget(dialog)  # type: ignore[attr-defined]
    assert all(scale.value() is None for scale in dialog.scores.values())
    assert not dialog.save.isEnabled() and "controllability" in dialog.save.toolTip()
    dialog.scores["controllability"].set_value(7)
    dialog.scores["predictability"].set_value(3)
    dialog.accept()
    assert dialog.result() != dialog.DialogCode.Accepted  # effort still missing
    assert not dialog.save.isEnabled()
    dialog.scores["effort"].set_value(10)
    assert dialog.save.isEnabled()
    dialog.comment.setPlainText("first line\nsecond line ")
    assert dialog.rating() == Rating(7, 3, 10, "first line\nsecond line")
    labels = [w.text() for w in dialog.findChildren(QtWidgets.QLabel)]
    assert "1 = exhausting" in labels and "10 = effortless" in labels


def test_a_practice_stint_comes_first_unrated_and_stays_out_of_the_analysis(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> None:
    from hstv_hil.race.analysis import study
    from hstv_hil.race.campaign import PRACTICE

    w, campaign, path = campaign_window_for(
        qtbot,
        vehicle,
        tmp_path,
        course_text=STRAIGHT,
        laps=1,
        driver="anna",
        practice=True,
        realtime=False,
        own_process=False,
    )
    race = w.race
    assert race is not None
    try:
        first = campaign.order("anna")[0]
        assert race.letter == PRACTICE and "law P" in w.windowTitle()
        assert w.law == campaign.controller()[0].law  # the controller's own law
        w.start()
        # the first rating asked for is the rated stint's: practice asked none (it would
        # have stopped the stints at P)
        qtbot.waitUntil(lambda: race.dialog is not None, timeout=60_000)  # type: ignore[attr-defined]
        assert race.letter == first and race.dialog.windowTitle() == f"Rate law {first}"  # type: ignore[union-attr]
        assert w.law == campaign.laws[first]
        rate(w, (6, 6, 6), "")
    finally:
        w.close()
    with Campaign.open(path) as c:
        (practice,) = [s for s in c.stints("anna", practice=True) if s.letter == PRACTICE]
        assert len(practice.laps) == 1 and practice.rating is None and practice.position == 0
        letters = [s.letter for s in c.stints("anna")]  # the rated ones: practice left out
        assert letters[0] == first and PRACTICE not in letters
        assert PRACTICE not in c.laws
        assert all(PRACTICE not in a.means for a in study(c, automatic=False))
    campaign.close()


def test_the_next_stint_waits_paused_for_f5_and_its_countdown(
    qtbot: object, campaign_window: tuple[MainWindow, Path]
) -> None:
    """Lock-step, in this process, the countdown on the window's clock: after the rating the
    next stint is set up at the start and nothing moves (simulated time stands) until F5 and
    3, 2, 1; after the last stint the loop stops."""
    w, path = campaign_window
    race = w.race
    assert race is not None
    now = [100.0]
    w.start()
    qtbot.waitUntil(lambda: race.dialog is not None, timeout=60_000)  # type: ignore[attr-defined]
    assert race.hud_state().notices  # the first stint's lap notices
    rate(w, (6, 6, 6), "")
    assert race.awaiting_start and w.session.paused and race.dialog is None
    assert race.hud_state().countdown == "F5 to start" and not race.timer.lap_running
    assert race.hud_state().notices == []  # a blind stint change: nothing of the last shows
    seq = w.session.seq
    qtbot.wait(300)  # type: ignore[attr-defined]
    assert w.session.seq == seq and w.session.paused  # not rolling on by itself
    w.clock, w.countdown_s = (lambda: now[0]), 3.0
    w.start()
    w.redraw()
    assert w.hud.state.countdown == "3" and w.session.paused
    now[0] += 3.1
    w.redraw()
    assert not w.session.paused and w.hud.state.countdown == "GO" and not race.awaiting_start
    qtbot.waitUntil(lambda: race.dialog is not None, timeout=60_000)  # type: ignore[attr-defined]
    rate(w, (5, 5, 5), "")
    now[0] += 1.1  # GO shows for a second
    w.redraw()
    assert race.finished and not w.session.running and race.hud_state().countdown is None
    with Campaign.open(path) as c:
        assert c.next_stint("anna") is None


def test_backspace_in_a_campaign_asks_and_a_confirmed_restart_is_kept_apart(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> None:
    """Lock-step: braked to a stop inside its first lap, the lap cannot end by itself.
    Backspace asks (nothing happens on "No"); "Yes" restarts it, stored as a restart, which
    neither counts as one of the stint's laps nor enters the analysis or the completion."""
    from hstv_hil.race.analysis import campaign_cells, completion

    window, campaign, path = campaign_window_for(
        qtbot,
        vehicle,
        tmp_path,
        course_text=STOPS_SHORT,
        laps=1,
        driver="anna",
        realtime=False,
        own_process=False,
    )
    race = window.race
    assert race is not None
    window.brake.setValue(100)
    window.start()
    qtbot.waitUntil(lambda: race.timer.lap_running, timeout=30_000)  # type: ignore[attr-defined]
    Key, Button = QtCore.Qt.Key, QtWidgets.QMessageBox.StandardButton
    qtbot.keyClick(window, Key.Key_Backspace)  # type: ignore[attr-defined]
    box = window.restart_box
    assert box is not None and box.isVisible() and "left out of the analysis" in box.text()
    box.done(Button.No)
    assert window.restart_box is None and race.timer.lap_running and race.lap_number == 1
    qtbot.keyClick(window, Key.Key_Backspace)  # type: ignore[attr-defined]
    assert window.restart_box is not None
    window.restart_box.done(Button.Yes)
    qtbot.waitUntil(lambda: race.lap_number == 2, timeout=30_000)  # type: ignore[attr-defined]
    assert race.counted == 0 and race.hud_state().lap == "lap 1 of 1"  # still to drive
    with Campaign.open(path) as c:
        (stint,) = c.stints("anna")
        (lap,) = stint.laps
        assert lap.restarted and not lap.finished and lap.lap == 1
        assert c.next_stint("anna") == (stint.letter, 2)  # the lap is still to be driven
        score, _ = campaign_cells(c, automatic=False)
        (done,) = [x for x in completion(c, automatic=False) if x.law == stint.letter]
    assert score == {} and done.laps == 0 and done.restarts == (("anna", 1),)
    window.close()
    campaign.close()


def test_a_second_window_for_the_same_driver_is_refused_at_start(
    qtbot: object, vehicle: VehicleParams, tmp_path: Path
) -> None:
    """Another live process holds anna in this campaign (as a second window would): refused
    in one line before anything is written; once that process is gone its lock is taken
    over, and closing the window releases it."""
    import socket
    import sqlite3
    import subprocess
    import sys

    from hstv_hil.config import ConfigError

    _, campaign, path = campaign_window_for(
        qtbot, vehicle, tmp_path, course_text=STRAIGHT, laps=1, driver="ben",
        realtime=False, own_process=False,
    )  # fmt: skip
    course, config, cal = campaign.course(), *load_controller("paper")

    def window_for_anna() -> MainWindow:
        settings = QtCore.QSettings(str(tmp_path / "gui.ini"), QtCore.QSettings.Format.IniFormat)
        w = MainWindow(vehicle, config, cal, race=RaceSetup(course, campaign, "anna"),
                       initial=course_start(course), settings=settings, realtime=False,
                       own_process=False)  # fmt: skip
        qtbot.addWidget(w)  # type: ignore[attr-defined]
        return w

    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        db = sqlite3.connect(path)
        db.execute(
            "INSERT INTO locks VALUES ('anna', ?, ?, '2026-12-20T07:00:00+00:00')",
            (other.pid, socket.gethostname()),
        )
        db.commit()
        db.close()
        with pytest.raises(ConfigError, match=rf"anna is already driving this campaign in "
                           rf"another window \(process {other.pid}, since"):  # fmt: skip
            window_for_anna()
    finally:
        other.kill()
        other.wait()
    with Campaign.open(path) as c:  # the refused window wrote no stint
        assert c.stints("anna") == []
    w = window_for_anna()  # its process is gone: the lock is taken over
    with Campaign.open(path) as c:
        assert c.stints("anna") != []
    w.close()
    db = sqlite3.connect(path)
    assert db.execute("SELECT count(*) FROM locks WHERE driver = 'anna'").fetchone() == (0,)
    db.close()
    campaign.close()
