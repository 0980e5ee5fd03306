"""Driving by keyboard on the keys' own timing, the wheel at the law's lock, pedals that ramp,
gear changes a gearbox would refuse (pytest-qt where a window is needed; blind stints:
test_race.py, beside the campaign window)."""

from __future__ import annotations

import math

import pytest
from PySide6 import QtCore
from pytestqt.qtbot import QtBot

from hstv_hil.gui.driving import KeyboardControls, gear_refusal, top_speed_kmh
from hstv_hil.gui.window import MainWindow
from hstv_hil.model.params import VehicleParams
from hstv_hil.realtime.telemetry import COLUMN

Key = QtCore.Qt.Key


def tap(frames: list[float], press: float = 0.0, release: float = 0.1) -> KeyboardControls:
    """Left pressed at ``press``, released at ``release``, the controls advanced at frames."""
    k = KeyboardControls(lock_deg=60.0)
    events = sorted([(press, "press"), (release, "release")] + [(t, "frame") for t in frames])
    for t, what in events:
        if what == "press":
            k.press("left", t)
        elif what == "release":
            k.release("left", t)
        else:
            k.advance(t)
    k.advance(1.0)
    return k


@pytest.mark.parametrize(
    "frames",
    [
        [i / 60 for i in range(60)],  # 60 frames/s
        [i / 12 for i in range(12)],  # 12 frames/s (the busy machine)
        [0.003, 0.17, 0.171, 0.5],  # irregular, one frame inside the tap
        [],  # no frame at all until 1 s
    ],
)
def test_a_tap_turns_the_wheel_by_rate_times_duration_whatever_the_frames(
    frames: list[float],
) -> None:
    k = tap(frames)
    assert k.angle_deg == pytest.approx(60.0 * 0.1, abs=1e-12)  # and it stays there
    assert not k.centring


def test_the_wheel_stops_at_the_lock_and_centres_only_when_asked() -> None:
    k = KeyboardControls(lock_deg=45.0)
    k.press("right", 0.0)
    k.advance(5.0)
    assert k.angle_deg == -45.0  # the law's lock, not a mechanical stop beyond it
    k.release("right", 5.0)
    k.advance(9.0)
    assert k.angle_deg == -45.0  # held
    k.press("centre", 9.0)
    k.release("centre", 9.05)  # a tap is enough: it goes on to the centre
    k.advance(9.2)
    assert k.angle_deg == pytest.approx(-45.0 + 120.0 * 0.2)
    k.advance(10.0)
    assert k.angle_deg == 0.0 and not k.centring
    k.set_lock(30.0)
    k.set_angle(50.0, 10.0)
    assert k.angle_deg == 30.0


def test_the_pedals_ramp_while_held() -> None:
    k = KeyboardControls(lock_deg=60.0)
    k.press("accelerate", 0.0)
    k.advance(0.5)
    assert k.accelerator == pytest.approx(0.25)
    k.release("accelerate", 1.0)
    k.advance(3.0)
    assert k.accelerator == pytest.approx(0.5)  # stays where it was let go
    k.press("decelerate", 3.0)
    k.release("decelerate", 3.2)
    assert k.accelerator == pytest.approx(0.4)
    k.press("brake", 4.0)
    k.advance(4.3)
    assert k.brake == pytest.approx(0.3)  # proportional to how long B is held
    k.advance(6.0)
    assert k.brake == 1.0
    k.release("brake", 6.0)
    k.advance(6.1)
    assert k.brake == pytest.approx(0.6)
    k.advance(7.0)
    assert k.brake == 0.0


def test_a_gearbox_refuses_reverse_at_speed_and_an_over_rev(vehicle: VehicleParams) -> None:
    # the gear's top speed from the vehicle file alone: rated engine speed through i_GB, the
    # summing planetary (k + 1) / k and i_FD to the drive wheel, times its radius
    tr = vehicle.transmission
    for gear, i_gb in zip(vehicle.forward_gears, tr.forward_ratios, strict=True):
        w_wheel = (
            vehicle.engine.rated_rpm
            * 2
            * math.pi
            / 60
            / i_gb
            * (tr.planetary_k + 1)
            / (tr.planetary_k * tr.final_drive_ratio)
        )
        v = 3.6 * w_wheel * vehicle.running_gear.drive_wheel_radius_m
        assert top_speed_kmh(vehicle, gear) == pytest.approx(v)
    assert gear_refusal(vehicle, "3", "R", 29.0).startswith("R refused at 29 km/h")
    assert gear_refusal(vehicle, "3", "R", 2.0) == ""
    assert "rolling back" in gear_refusal(vehicle, "R", "1", -10.0)
    assert "over-rev" in gear_refusal(vehicle, "4", "1", 50.0)
    assert "over-rev" in gear_refusal(vehicle, "N", "2", 40.0)  # out of neutral, too fast
    assert gear_refusal(vehicle, "3", "4", 50.0) == ""
    assert gear_refusal(vehicle, "4", "N", 60.0) == ""


def test_held_keys_steer_the_window_on_their_own_timing(window: MainWindow, qtbot: QtBot) -> None:
    """The window reads its clock at each key event and frame: a 0.1 s tap with frames at
    odd times turns the wheel 6 deg, which the Session gets; released, the wheel stays."""
    now = [100.0]
    window.clock = lambda: now[0]
    window.keys.t = now[0]
    qtbot.keyPress(window, Key.Key_Left)
    for dt in (0.013, 0.061):  # two frames inside the tap, at no particular rate
        now[0] += dt
        window.drive_by_keys()
    now[0] = 100.1
    qtbot.keyRelease(window, Key.Key_Left)
    for dt in (0.2, 0.5):
        now[0] += dt
        window.drive_by_keys()
    assert window.wheel.angle_deg == pytest.approx(6.0, abs=1e-9)
    assert window.session.driver.steering_angle_deg == window.wheel.angle_deg
    qtbot.keyPress(window, Key.Key_Right)
    now[0] += 3.0
    window.drive_by_keys()
    assert window.wheel.angle_deg == -window.law.alpha_max_deg  # the law's lock


def test_a_refused_gear_change_is_shown_in_the_view(window: MainWindow, qtbot: QtBot) -> None:
    """The window's vehicle rolls at 18 km/h in 2nd: R and 1st (tops out at 17 km/h) are
    refused with the reason over the view; 3rd is taken."""
    qtbot.keyClick(window, Key.Key_F5)
    qtbot.waitUntil(lambda: window.session.seq > 20, timeout=20000)
    window.accel.setValue(40)
    qtbot.waitUntil(
        lambda: window._n > 0 and window._buf[window._n - 1, COLUMN["vx_m_s"]] > 4.0, timeout=10000
    )
    qtbot.keyClick(window, Key.Key_R)
    assert window.session.driver.gear == "2" and window.hud.flash != ""
    assert window.hud.flash.startswith("R refused at")
    assert window.statusBar().currentMessage() == window.hud.flash
    qtbot.keyClick(window, Key.Key_1)
    assert window.session.driver.gear == "2" and "over-rev" in window.hud.flash
    assert [b.text() for b in window.gears.buttons() if b.isChecked()] == ["2"]
    qtbot.keyClick(window, Key.Key_3)
    assert window.session.driver.gear == "3"


def test_the_engineers_window_shows_everything(window: MainWindow) -> None:
    assert not window.blind
    assert not window.instruments.values["h"].isHidden() and window.view.required.isVisible()
