"""Sensor-fault detection: each fault kind enters trn_emergency; healthy signals never do."""

from __future__ import annotations

import dataclasses
import math

import pytest

from hstv_hil.signals import SENSORS_WITHOUT_GYRO, Fault, Measurements, Mode, SensorOk
from tests.control.helpers import calibration, cruising, paper_controller, run

CAL = calibration()
BASE = cruising(CAL)


def with_(**kw: object) -> Measurements:
    return dataclasses.replace(BASE, **kw)  # type: ignore[arg-type]


INSTANT_FAULTS = [
    (with_(sensor_ok=SENSORS_WITHOUT_GYRO & ~SensorOk.WHEEL_LEFT), Fault.WHEEL_LEFT_MISSING),
    (with_(sensor_ok=SENSORS_WITHOUT_GYRO & ~SensorOk.WHEEL_RIGHT), Fault.WHEEL_RIGHT_MISSING),
    (with_(wheel_left_rad_s=math.nan), Fault.WHEEL_LEFT_MISSING),
    (with_(wheel_right_rad_s=math.inf), Fault.WHEEL_RIGHT_MISSING),
    (with_(sensor_ok=SENSORS_WITHOUT_GYRO & ~SensorOk.ENGINE), Fault.ENGINE_MISSING),
    (with_(wheel_left_rad_s=150.0), Fault.WHEEL_LEFT_OUT_OF_RANGE),
    (with_(wheel_right_rad_s=-150.0), Fault.WHEEL_RIGHT_OUT_OF_RANGE),
    (with_(engine_rad_s=500.0), Fault.ENGINE_OUT_OF_RANGE),
    (with_(engine_rad_s=-5.0), Fault.ENGINE_OUT_OF_RANGE),  # below a crank rocking back
]


@pytest.mark.parametrize(("bad", "fault"), INSTANT_FAULTS)
def test_missing_and_out_of_range_enter_emergency_after_the_debounce(
    bad: Measurements, fault: Fault
) -> None:
    c = paper_controller()
    debounce = c.config.faults.debounce_ticks
    out = run(c, [BASE] * 10 + [bad] * debounce)
    assert all(cmd.mode is Mode.STRAIGHT for cmd in out[: 10 + debounce - 1])
    assert out[-1].mode is Mode.TRN_EMERGENCY and out[-1].fault is fault


@pytest.mark.parametrize(("bad", "fault"), INSTANT_FAULTS)
def test_a_glitch_shorter_than_the_debounce_is_ignored(bad: Measurements, fault: Fault) -> None:
    c = paper_controller()
    glitch = [bad] * (c.config.faults.debounce_ticks - 1)
    out = run(c, ([BASE] * 5 + glitch) * 4 + [BASE] * 5)
    assert all(cmd.mode is Mode.STRAIGHT and cmd.fault is Fault.NONE for cmd in out)


@pytest.mark.parametrize("side", ["left", "right"])
def test_a_stuck_wheel_speed_enters_emergency(side: str) -> None:
    """One wheel signal frozen while the other accelerates at 10 rad/s^2."""
    c = paper_controller()
    frozen = BASE.wheel_left_rad_s
    samples = []
    for i in range(100):
        moving = frozen + 0.1 * i
        left, right = (frozen, moving) if side == "left" else (moving, frozen)
        samples.append(with_(wheel_left_rad_s=left, wheel_right_rad_s=right))
    out = run(c, samples)
    first = next(i for i, cmd in enumerate(out) if cmd.mode is Mode.TRN_EMERGENCY)
    expected = Fault.WHEEL_LEFT_STUCK if side == "left" else Fault.WHEEL_RIGHT_STUCK
    assert out[first].fault is expected
    # not before the stuck time (0.3 s) and the other side's 2 rad/s change
    assert 0.3 <= first * 0.01 <= 0.35


def test_both_signals_constant_is_not_stuck() -> None:
    """A quantised signal of a steady vehicle is constant on both sides: healthy."""
    out = run(paper_controller(), [BASE] * 500)
    assert all(cmd.mode is Mode.STRAIGHT for cmd in out)


def test_implausible_speed_difference_enters_emergency() -> None:
    """The sides differ by more than the HSSM can make at this engine speed (full
    displacement gives ~11 rad/s at 183 rad/s engine speed; here 30 rad/s)."""
    c = paper_controller()
    bad = with_(
        wheel_left_rad_s=BASE.wheel_left_rad_s - 15, wheel_right_rad_s=BASE.wheel_right_rad_s + 15
    )
    out = run(c, [BASE] * 5 + [bad] * 11)
    assert out[-2].mode is Mode.STRAIGHT  # 0.1 s persistence
    assert out[-1].mode is Mode.TRN_EMERGENCY and out[-1].fault is Fault.WHEEL_SPEEDS_IMPLAUSIBLE


def test_a_difference_the_hssm_can_make_is_plausible() -> None:
    w = BASE.wheel_left_rad_s
    ok = with_(wheel_left_rad_s=w - 5.0, wheel_right_rad_s=w + 5.0)  # 10 rad/s at full h
    out = run(paper_controller(), [ok] * 200)
    assert all(cmd.mode is not Mode.TRN_EMERGENCY for cmd in out)


def test_emergency_pump_follows_the_steering_deviation_and_is_left_safely() -> None:
    c = paper_controller()
    cfg = c.config
    lost = with_(sensor_ok=SENSORS_WITHOUT_GYRO & ~SensorOk.WHEEL_LEFT)
    out = run(c, [lost] * 5)
    assert out[-1].mode is Mode.TRN_EMERGENCY
    # wheel turned to 31 deg: deflection 0.5 -> h = 0.5 * h_at_lock (after the rate limit)
    turned = dataclasses.replace(lost, steering_angle_deg=31.0)
    out = run(c, [turned] * 50, t0=0.05)
    assert out[-1].pump_h == pytest.approx(0.5 * cfg.emergency.h_at_lock)
    assert not any(cmd.gearbox_brake for cmd in out)
    assert all(cmd.fault is Fault.WHEEL_LEFT_MISSING for cmd in out)
    # signal back, wheel still turned: stays in emergency however long
    healthy_turned = dataclasses.replace(BASE, steering_angle_deg=31.0)
    out = run(c, [healthy_turned] * 300, t0=0.55)
    assert all(cmd.mode is Mode.TRN_EMERGENCY for cmd in out)
    # wheel centred: leaves to straight (recovery time 1 s already passed)
    out = run(c, [BASE] * 2, t0=3.55)
    assert out[0].mode is Mode.STRAIGHT and out[0].fault is Fault.NONE


def test_emergency_is_not_left_before_the_recovery_time() -> None:
    c = paper_controller()
    recovery = c.config.faults.recovery_time_s
    lost = with_(wheel_right_rad_s=math.nan)
    run(c, [lost] * 5)
    n = round(recovery / 0.01)
    out = run(c, [BASE] * (n + 5), t0=0.05)
    first = next(i for i, cmd in enumerate(out) if cmd.mode is Mode.STRAIGHT)
    assert n - 2 <= first <= n  # the last fault tick was at 0.04 s: healthy from 1.04 s


def test_a_gear_the_calibration_does_not_know_is_a_fault() -> None:
    """An ECU calibrated for the 4-gear vehicle driven in a 5-gear one's fifth gear: no
    feed-forward from a ratio it does not have, trn_emergency with gear_unknown."""
    c = paper_controller()
    good = dataclasses.replace(cruising(CAL, "4"), steering_angle_deg=10.0)
    fifth = dataclasses.replace(good, gear="5")
    out = run(c, [good] * 50 + [fifth] * 20)
    assert out[49].fault is Fault.NONE
    assert out[-1].mode is Mode.TRN_EMERGENCY and out[-1].fault is Fault.GEAR_UNKNOWN
