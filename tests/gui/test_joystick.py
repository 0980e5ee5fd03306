"""Real wheels through SDL2, tested with SDL's own virtual joystick (a real SDL device)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

sdl2 = pytest.importorskip("sdl2")

from PySide6 import QtCore  # noqa: E402
from pytestqt.qtbot import QtBot  # noqa: E402

from hstv_hil.gui.joystick import (  # noqa: E402
    AxisMap,
    Joystick,
    calibrated,
    load_joystick_config,
    save_joystick_config,
)
from hstv_hil.gui.window import MainWindow  # noqa: E402


class VirtualWheel:
    """An SDL virtual wheel with 3 axes and 6 buttons, plugged in and out at will."""

    def __init__(self) -> None:
        assert sdl2.SDL_Init(sdl2.SDL_INIT_JOYSTICK) == 0
        self.index = -1
        self.handle = None

    def plug(self) -> None:
        self.index = sdl2.SDL_JoystickAttachVirtual(sdl2.SDL_JOYSTICK_TYPE_WHEEL, 3, 6, 0)
        assert self.index >= 0, sdl2.SDL_GetError()
        self.handle = sdl2.SDL_JoystickOpen(self.index)
        for axis in (1, 2):
            self.axis(axis, 32767)  # pedals released

    def unplug(self) -> None:
        sdl2.SDL_JoystickClose(self.handle)
        sdl2.SDL_JoystickDetachVirtual(self.index)
        self.handle = None

    def axis(self, axis: int, value: int) -> None:
        sdl2.SDL_JoystickSetVirtualAxis(self.handle, axis, value)

    def button(self, button: int, down: bool) -> None:
        sdl2.SDL_JoystickSetVirtualButton(self.handle, button, int(down))


@pytest.fixture
def wheel() -> Iterator[VirtualWheel]:
    w = VirtualWheel()
    w.plug()
    yield w
    if w.handle is not None:
        w.unplug()


def test_axis_map_centre_range_dead_zone_invert() -> None:
    a = AxisMap(centre=1000.0, half_range=10000.0, dead_zone=0.1, invert=False)
    assert a.value(1000.0) == 0.0 and a.value(1900.0) == 0.0  # inside the dead zone
    assert a.value(11000.0) == 1.0 and a.value(-9000.0) == -1.0
    assert a.value(6000.0) == pytest.approx((0.5 - 0.1) / 0.9)
    assert AxisMap(invert=True).value(16384) == pytest.approx(-0.5, abs=0.03)
    assert AxisMap(invert=True).pedal(32767) == 0.0 and AxisMap(invert=True).pedal(-32768) == 1.0


def test_shipped_configs_load_and_calibration_round_trips(tmp_path: Path) -> None:
    racing = load_joystick_config("racing-wheel")
    assert racing.steering_lock_deg == 450.0 and racing.brake is not None
    cfg = calibrated(
        load_joystick_config("default"),
        centre=-300.0,
        extreme=20000.0,
        dead_zone=0.05,
        invert=False,
    )
    assert cfg.steering.half_range == 20300.0
    save_joystick_config(cfg, tmp_path / "j.toml")
    assert load_joystick_config(str(tmp_path / "j.toml")) == cfg


def test_the_wheel_steers_and_survives_hot_plug(wheel: VirtualWheel) -> None:
    js = Joystick(load_joystick_config("racing-wheel"))
    wheel.axis(0, -16384)  # half left (SDL: negative = left)
    state = js.poll()
    assert state is not None and state.steering_deg == pytest.approx(225.0, rel=0.03)
    assert state.accelerator == 0.0 and state.brake == 0.0
    wheel.axis(1, -32768)  # accelerator floored
    wheel.button(4, True)
    state = js.poll()
    assert state is not None and state.accelerator == 1.0 and 4 in state.pressed
    assert 4 not in (js.poll() or state).pressed  # an edge, once
    wheel.unplug()
    assert js.poll() is None and not js.connected  # unplugged: no state, no error
    wheel.plug()
    wheel.axis(0, 16384)
    state = js.poll()
    assert state is not None and state.steering_deg == pytest.approx(-225.0, rel=0.03)


def test_wheel_buttons_do_not_drive_while_the_dialog_maps_them(
    qtbot: QtBot, window: MainWindow, wheel: VirtualWheel
) -> None:
    window.joystick = Joystick(load_joystick_config("racing-wheel"))  # button 4: gear up
    window.set_gear("1")
    window._calibrating = True  # as while calibrate_wheel's dialog is open
    wheel.button(4, True)
    for _ in range(5):
        window.redraw()
    assert window.session.driver.gear == "1"
    wheel.button(4, False)
    window._calibrating = False
    wheel.button(4, True)
    qtbot.waitUntil(lambda: window.session.driver.gear == "2", timeout=3000)


def test_the_window_takes_the_wheel_and_falls_back_to_keys(
    qtbot: QtBot, window: MainWindow, wheel: VirtualWheel
) -> None:
    cfg = load_joystick_config("racing-wheel")
    window.joystick = Joystick(cfg)
    wheel.axis(0, -6554)  # a fifth of the way left
    expected = cfg.steering.value(-6554) * cfg.steering_lock_deg  # ~83 deg after the dead zone
    lock = window.law.alpha_max_deg
    expected = max(-lock, min(lock, expected))  # the window's wheel stops at the law's lock
    qtbot.waitUntil(lambda: abs(window.wheel.angle_deg - expected) < 1.0, timeout=3000)
    assert window.session.driver.steering_angle_deg == window.wheel.angle_deg
    window.set_gear("1")
    wheel.button(4, True)  # gear up
    qtbot.waitUntil(lambda: window.session.driver.gear == "2", timeout=3000)
    wheel.button(0, True)  # turn-in-place button
    qtbot.waitUntil(lambda: window.session.driver.turn_in_place, timeout=3000)
    wheel.unplug()
    qtbot.waitUntil(lambda: window.wheel.angle_deg == 0.0, timeout=5000)  # unplugged: centred
    qtbot.keyPress(window, QtCore.Qt.Key.Key_Left)
    qtbot.waitUntil(lambda: window.wheel.angle_deg > 10.0, timeout=5000)  # the keys steer again
    qtbot.keyRelease(window, QtCore.Qt.Key.Key_Left)


def test_the_calibration_dialog_sets_centre_range_and_saves(
    qtbot: QtBot, wheel: VirtualWheel, tmp_path: Path
) -> None:
    from hstv_hil.gui.calibration import CalibrationDialog

    js = Joystick(load_joystick_config("default"))
    dialog = CalibrationDialog(js, tmp_path / "wheel.toml")
    qtbot.addWidget(dialog)
    wheel.axis(0, 800)  # a wheel whose straight-ahead reads 800
    js.poll()
    dialog.set_centre()
    dialog.sweep.setChecked(True)
    for raw in (5000, 20800, -9000, 1000):  # swept to full lock: 20 000 either side
        wheel.axis(0, raw)
        dialog.refresh()
    dialog.dead_zone.setValue(0.05)
    dialog.save()
    saved = load_joystick_config(str(tmp_path / "wheel.toml"))
    assert saved.steering.centre == 800.0 and saved.steering.half_range == 20000.0
    assert saved.steering.dead_zone == 0.05
    wheel.axis(0, 800 - 20000)  # full left
    state = js.poll()
    assert state is not None and state.steering_deg == pytest.approx(90.0)


def test_the_dialog_maps_pedals_buttons_and_lock_with_live_bars(
    qtbot: QtBot, wheel: VirtualWheel, tmp_path: Path
) -> None:
    from hstv_hil.gui.calibration import CalibrationDialog

    js = Joystick(load_joystick_config("default"))  # pedals and buttons unmapped
    dialog = CalibrationDialog(js, tmp_path / "wheel.toml", law_lock_deg=30.0)
    qtbot.addWidget(dialog)
    dialog.lock.setValue(450.0)
    accel, brake = dialog.pedals["accelerator"], dialog.pedals["brake"]
    accel.axis.setCurrentIndex(2)  # axis 1
    brake.axis.setCurrentIndex(3)  # axis 2
    wheel.axis(1, 30000)  # this pedal reads 30000 released and -31000 floored
    dialog.set_pedal("accelerator", "released")
    wheel.axis(1, -31000)
    dialog.set_pedal("accelerator", "pressed")
    wheel.axis(2, -20000)  # and this one the other way round
    dialog.set_pedal("brake", "released")
    wheel.axis(2, 20000)
    dialog.set_pedal("brake", "pressed")
    dialog.listen("gear_up_button")
    wheel.button(3, True)
    js.poll()  # another reader (the window's frame) takes the press edge first
    dialog.refresh()
    wheel.button(3, False)
    assert dialog.buttons["gear_up_button"] == 3 and dialog.listening is None
    wheel.axis(1, -500)  # accelerator half-way: (30000 - -500) / 61000
    wheel.axis(2, 10000)  # brake three quarters
    wheel.axis(0, -3277)  # a tenth left: ~37 deg of a 450 deg wheel, past a 30 deg law lock
    dialog.refresh()
    assert accel.bar.value() == round(100 * 30500 / 61000) and brake.bar.value() == 75
    angle = js.config.steering.value(-3277) * 450.0  # (0.1 - dead zone) / (1 - dead zone)
    assert dialog.steering_bar.format() == f"{angle:+.1f} deg" and angle > 30.0
    assert "law's lock: +30.0" in dialog.steering_now.text()
    dialog.save()
    saved = load_joystick_config(str(tmp_path / "wheel.toml"))
    assert saved.steering_lock_deg == 450.0 and saved.gear_up_button == 3
    assert saved.accelerator is not None and saved.brake is not None
    assert saved.accelerator.axis == 1 and saved.brake.axis == 2
    assert saved.accelerator.pedal(30000) == 0.0 and saved.accelerator.pedal(-31000) == 1.0
    assert saved.brake.pedal(-20000) == 0.0 and saved.brake.pedal(20000) == 1.0
    assert saved.brake.pedal(0.0) == pytest.approx(0.5)  # no dead spot half-way down
