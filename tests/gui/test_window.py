"""The driver's window, offscreen (pytest-qt): keys, mouse, controls and links reach the
Session, and the vehicle answers."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtWidgets
from pytestqt.qtbot import QtBot

from hstv_hil.cli import main
from hstv_hil.gui.window import MainWindow
from hstv_hil.model.plant import InitialState
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.signals import Mode
from tests.gui.conftest import WindowFactory

Key = QtCore.Qt.Key


def latest(w: MainWindow, name: str) -> float:
    rows = w.session.read_since(max(w.session.seq - 1, 0)).rows
    return float(rows[-1, COLUMN[name]])


def start(w: MainWindow, qtbot: QtBot) -> None:
    qtbot.keyClick(w, Key.Key_F5)
    qtbot.waitUntil(lambda: w.session.seq > 20, timeout=20000)  # the loop's process starts


def test_keys_turn_the_wheel_and_the_vehicle(window: MainWindow, qtbot: QtBot) -> None:
    start(window, qtbot)
    window.accel.setValue(50)
    qtbot.keyPress(window, Key.Key_Left)
    qtbot.waitUntil(lambda: window.wheel.angle_deg > 20.0, timeout=5000)
    assert window.session.driver.steering_angle_deg == window.wheel.angle_deg
    qtbot.waitUntil(lambda: latest(window, "yaw_rate_rad_s") > 0.05, timeout=5000)  # turns left
    heading_turning = latest(window, "heading_rad")
    qtbot.keyRelease(window, Key.Key_Left)
    held = window.keys.angle_deg  # the angle at the release (the next frame shows it)
    qtbot.waitUntil(lambda: window.wheel.angle_deg == held, timeout=3000)
    qtbot.wait(100)
    assert window.wheel.angle_deg == held  # let go, the wheel stays (tests/gui/test_driving.py)
    qtbot.keyClick(window, Key.Key_C)
    qtbot.waitUntil(lambda: window.wheel.angle_deg == 0.0, timeout=3000)  # centred when asked
    qtbot.keyPress(window, Key.Key_Right)
    qtbot.wait(400)
    qtbot.keyRelease(window, Key.Key_Right)
    assert heading_turning > 0.0


def test_a_mouse_drag_turns_the_wheel(window: MainWindow, qtbot: QtBot) -> None:
    wheel = window.wheel
    c = wheel.rect().center()
    r = min(wheel.width(), wheel.height()) // 3
    qtbot.mousePress(wheel, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(c.x() + r, c.y()))
    qtbot.mouseMove(wheel, QtCore.QPoint(c.x(), c.y() - r))  # a quarter turn counter-clockwise
    qtbot.mouseRelease(wheel, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(c.x(), c.y() - r))
    assert wheel.angle_deg == window.law.alpha_max_deg  # dragged 90 deg: stops at the lock
    assert window.session.driver.steering_angle_deg == wheel.angle_deg


def test_gear_and_turn_in_place_keys_reach_the_controller(window: MainWindow, qtbot: QtBot) -> None:
    start(window, qtbot)
    qtbot.keyClick(window, Key.Key_3)
    qtbot.waitUntil(lambda: latest(window, "gear") == 3.0, timeout=3000)
    qtbot.keyClick(window, Key.Key_N)
    qtbot.keyPress(window, Key.Key_B)  # brake to a stop in neutral
    qtbot.waitUntil(lambda: abs(latest(window, "vx_m_s")) < 0.3, timeout=15000)
    qtbot.keyRelease(window, Key.Key_B)
    qtbot.keyPress(window, Key.Key_Space)
    qtbot.waitUntil(lambda: latest(window, "mode") == Mode.TRN_B2, timeout=3000)
    assert latest(window, "gearbox_brake_cmd") == 1.0 and window.session.driver.turn_in_place
    qtbot.keyRelease(window, Key.Key_Space)
    qtbot.waitUntil(lambda: latest(window, "mode") == Mode.STRAIGHT, timeout=3000)


def test_the_e_key_holds_the_starter(window: MainWindow, qtbot: QtBot) -> None:
    """Held E cranks the engine (the way back from a stall; tests/test_closedloop.py)."""
    qtbot.keyPress(window, Key.Key_E)
    assert window.session.driver.starter
    qtbot.keyRelease(window, Key.Key_E)
    assert not window.session.driver.starter
    qtbot.keyClick(window, Key.Key_7)  # the 18 t vehicle has 4 forward gears: ignored
    assert window.session.driver.gear != "7"


def test_start_pause_reset(window: MainWindow, qtbot: QtBot) -> None:
    assert window.session.seq == 0
    start(window, qtbot)
    qtbot.keyClick(window, Key.Key_P)
    qtbot.wait(100)
    paused_at = window.session.seq
    qtbot.wait(300)
    assert window.session.seq == paused_at
    qtbot.keyClick(window, Key.Key_P)
    qtbot.waitUntil(lambda: window.session.seq > paused_at + 10, timeout=3000)
    t_before = latest(window, "t_s")
    qtbot.keyClick(window, Key.Key_Backspace)
    qtbot.waitUntil(lambda: latest(window, "t_s") < t_before, timeout=3000)
    assert latest(window, "tick") < 50


def test_the_controller_link_switches_while_running(window: MainWindow, qtbot: QtBot) -> None:
    """In-process -> software ECU over the virtual bus -> in-process with another law,
    without stopping: the loop keeps ticking and the CAN link misses nothing."""
    start(window, qtbot)
    session = window.session
    window.link_box.setCurrentText("virtual-ecu")
    qtbot.waitUntil(lambda: "simulator" in session.link_stats, timeout=5000)  # type: ignore[union-attr]
    seq = session.seq
    qtbot.waitUntil(lambda: session.seq > seq + 50, timeout=5000)
    can_stats = session.link_stats["simulator"]  # type: ignore[union-attr]
    assert can_stats["frames_received"] > 50 and can_stats["link_down_ticks"] == 0
    link_row = window.instruments.values["link"]
    qtbot.waitUntil(lambda: link_row.text() == "ecu, 0 ticks old", timeout=5000)
    window.law_box.setCurrentText("progressive")
    window.link_box.setCurrentText("in-process")
    qtbot.waitUntil(lambda: session.link_stats == {}, timeout=5000)  # type: ignore[union-attr]
    qtbot.waitUntil(lambda: link_row.text() == "in-process", timeout=5000)
    seq = session.seq
    qtbot.waitUntil(lambda: session.seq > seq + 50, timeout=5000)
    events = session.drain_events()
    assert [e.kind for e in events].count("link") >= 3, events
    assert not [e for e in events if e.kind == "error"]


def test_screenshot_of_a_driven_scenario(tmp_path: Path, qtbot: QtBot) -> None:
    png = tmp_path / "gui.png"
    argv = ["gui", "--screenshot", str(png), "--drive", "s-manoeuvre-steering", "--seconds", "4"]
    assert main(argv) == 0
    from PySide6 import QtGui

    image = QtGui.QImage(str(png))
    assert image.width() == 1400 and image.height() == 900
    pixels = np.array([image.pixelColor(x, 300).value() for x in range(0, 1400, 7)])
    assert pixels.std() > 10  # not a blank window


def test_headless_commands_import_no_gui(tmp_path: Path) -> None:
    code = (
        "import sys; from hstv_hil.cli import main; "
        f"assert main(['simulate', 's-manoeuvre', '--out', r'{tmp_path / 'r.csv'}']) == 0; "
        "print(sorted(m for m in ('PySide6', 'pyqtgraph') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().endswith("[]")


def test_pause_freezes_the_controls_and_a_reset_forgets_held_keys(
    qtbot: QtBot, lockstep_window: WindowFactory
) -> None:
    """On the window's clock (lock-step, in this process): a key pressed while paused does
    nothing and the pause's time is not integrated; a key held through a reset does not bring
    back the old angle, it steers again once released and pressed."""
    w = lockstep_window(initial=InitialState(speed_m_s=5.0, gear="2"))
    now = [time.monotonic() + 1000.0]  # the keys' clock only goes forwards
    w.clock = lambda: now[0]
    w.start()
    qtbot.waitUntil(lambda: w.session.seq > 5, timeout=30_000)
    qtbot.keyPress(w, Key.Key_Left)
    now[0] += 0.5
    w.drive_by_keys()
    turned = w.wheel.angle_deg
    assert turned > 5.0
    w.toggle_pause()
    now[0] += 2.0  # held through the pause: frozen
    w.drive_by_keys()
    assert w.wheel.angle_deg == turned
    qtbot.keyRelease(w, Key.Key_Left)
    qtbot.keyPress(w, Key.Key_Right)  # pressed while paused: ignored
    now[0] += 1.0
    w.drive_by_keys()
    assert w.wheel.angle_deg == turned and "right" not in w.keys.held
    qtbot.keyRelease(w, Key.Key_Right)
    w.toggle_pause()
    qtbot.keyPress(w, Key.Key_Left)
    now[0] += 0.2
    w.drive_by_keys()
    assert w.wheel.angle_deg > turned
    w.reset()  # Left still held
    now[0] += 0.5
    w.drive_by_keys()
    assert w.wheel.angle_deg == 0.0  # the old angle does not come back
    qtbot.keyRelease(w, Key.Key_Left)
    qtbot.keyPress(w, Key.Key_Left)
    now[0] += 0.3
    w.drive_by_keys()
    assert w.wheel.angle_deg > 0.0  # pressed again: it steers from the centre
    qtbot.keyRelease(w, Key.Key_Left)


def test_a_controller_config_named_wins_over_the_saved_law(lockstep_window: WindowFactory) -> None:
    """The last session saved "progressive"; a window opened for the paper's config as asked
    on the command line keeps its law, one opened without keeps the saved one."""
    asked = lockstep_window({"law": "progressive"}, restore_law=False)
    assert asked.law_box.currentText() == "linear" and asked.law.name == "linear"
    asked.close()
    saved = lockstep_window({"law": "progressive"})
    assert saved.law_box.currentText() == "progressive"


def test_a_dead_loop_is_said_in_the_view_and_f5_restarts_it(
    window: MainWindow, qtbot: QtBot
) -> None:
    """The loop's process killed (as a crash would): the view says so at its next frames,
    with the way back; F5 starts a new loop, which drives again."""
    import os
    import signal

    start(window, qtbot)
    os.kill(window.session._proc.pid, signal.SIGKILL)  # type: ignore[union-attr]
    qtbot.waitUntil(lambda: "died" in window.hud.alert, timeout=10_000)
    assert window.hud.alert.endswith("F5 restarts it") and not window.session.running
    assert "exit code -9" in window.hud.alert
    qtbot.keyClick(window, Key.Key_F5)
    qtbot.waitUntil(lambda: window.session.seq > 20, timeout=20_000)
    assert window.hud.alert == "" and window.session.running


def test_the_window_fits_700_px_and_its_side_column_scrolls(
    lockstep_window: WindowFactory,
) -> None:
    """At 1024 x 700 (it was at least 766 px high), a race panel in: the side column
    scrolls instead of pushing the window taller, and is wide enough for what it holds."""
    from hstv_hil.gui.race import RaceSetup
    from hstv_hil.race.runner import course_start
    from hstv_hil.scenarios.course import load_course

    course = load_course("slalom")
    w = lockstep_window(race=RaceSetup(course), initial=course_start(course))
    w.resize(1024, 700)
    QtWidgets.QApplication.processEvents()
    assert w.height() <= 700 and w.minimumSizeHint().height() <= 700
    scroll = w._side_scroll
    inner = scroll.widget()
    assert inner is not None and scroll.width() >= inner.minimumSizeHint().width()
    assert scroll.verticalScrollBar().maximum() > 0  # the rest is a scroll away


def test_a_fixed_camera_restored_from_the_settings_frames_the_course(
    lockstep_window: WindowFactory,
) -> None:
    from hstv_hil.gui.race import RaceSetup
    from hstv_hil.race.runner import course_start
    from hstv_hil.scenarios.course import load_course

    course = load_course("slalom")
    w = lockstep_window({"camera": "fixed"}, race=RaceSetup(course), initial=course_start(course))
    assert w.camera == "fixed"
    (x0, x1), (y0, y1) = w.view.viewRange()
    lo, hi = course.xy.min(axis=0), course.xy.max(axis=0)
    assert x0 <= lo[0] and x1 >= hi[0] and y0 <= lo[1] and y1 >= hi[1]  # all of it in view
