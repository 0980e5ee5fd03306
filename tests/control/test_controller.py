"""The controller on synthetic measurements: modes, pivot conditions, limits, conventions."""

from __future__ import annotations

import dataclasses
import itertools

import pytest

from hstv_hil.control.laws import pump_feedforward, speed_difference_required
from hstv_hil.signals import Command, Measurements, Mode
from tests.control.helpers import calibration, config, cruising, paper_controller, run

CAL = calibration()


def standstill(**kw: object) -> Measurements:
    fields: dict[str, object] = {"gear": "N", "engine_rad_s": 150.0, "turn_in_place": True}
    fields.update(kw)
    return Measurements(**fields)  # type: ignore[arg-type]


def slow_rolling(speed_m_s: float, **kw: object) -> Measurements:
    w = speed_m_s / CAL.drive_wheel_radius_m
    return standstill(wheel_left_rad_s=w, wheel_right_rad_s=w, **kw)


@pytest.mark.parametrize(
    ("m", "expected", "why"),
    [
        (standstill(), Mode.TRN_B2, "all pivot conditions"),
        (standstill(steering_angle_deg=20.0), Mode.TRN_B2, "all, wheel turned"),
        (slow_rolling(0.4), Mode.TRN_B2, "just below the speed limit"),
        (slow_rolling(0.6), Mode.STRAIGHT, "speed above the limit blocks"),
        (slow_rolling(0.6, steering_angle_deg=20.0), Mode.TRN_DEFAULT, "too fast: plain turn"),
        (standstill(gear="1"), Mode.STRAIGHT, "a gear engaged blocks"),
        (standstill(gear="R", steering_angle_deg=20.0), Mode.TRN_DEFAULT, "R blocks"),
        (standstill(turn_in_place=False), Mode.STRAIGHT, "button not pressed blocks"),
    ],
)
def test_pivot_conditions(m: Measurements, expected: Mode, why: str) -> None:
    out = run(paper_controller(), [m] * 3)
    assert out[-1].mode is expected, why
    assert out[-1].gearbox_brake is (expected is Mode.TRN_B2)


def test_pivot_pump_follows_the_yaw_rate_demand() -> None:
    """In trn_b2 the deflection sets a yaw-rate demand; the speed difference it needs is
    r dw / L = w_z (Eq. 13's slip factor on the pivot's kinematics)."""
    c = paper_controller()
    out = run(c, [standstill(steering_angle_deg=31.0)] * 300)
    d = c.diagnostics
    yaw_demand = 0.5 * c.config.pivot.yaw_rate_max_rad_s
    assert d.dw_req_rad_s * CAL.drive_wheel_radius_m / CAL.track_base_m == pytest.approx(yaw_demand)
    assert out[-1].pump_h > 0 and out[-1].curvature_req_1_m == 0.0


def test_release_button_mid_pivot_with_wheel_turned_gives_a_plain_turn() -> None:
    c = paper_controller()
    run(c, [standstill(steering_angle_deg=20.0)] * 5)
    out = run(c, [standstill(steering_angle_deg=20.0, turn_in_place=False)], t0=0.05)
    assert out[0].mode is Mode.TRN_DEFAULT and not out[0].gearbox_brake


def test_h_is_rate_limited_and_clipped() -> None:
    """Full lock in 4th asks for more than the pump has (Eq. 15 gives h > 1)."""
    c = paper_controller()
    assert pump_feedforward(0.1, "4", CAL) > 1.0
    out = run(c, [cruising(CAL, "4", steering_angle_deg=60.0)] * 100)
    h = [0.0] + [cmd.pump_h for cmd in out]
    step = c.config.speed_loop.h_rate_limit_per_s * 0.01
    assert max(abs(b - a) for a, b in itertools.pairwise(h)) <= step + 1e-12
    assert max(h) == 1.0


def test_integrator_does_not_wind_up_while_saturated() -> None:
    """Saturated for 3 s (the tracks cannot follow full lock in 4th), then the wheel eases to
    6 deg and the tracks run at exactly the speed difference it needs (zero error, so nothing
    would unwind a stored integral): h leaves the limit as fast as the rate limit allows and
    settles on the feed-forward."""
    c = paper_controller()
    straight = cruising(CAL, "4")
    speed = (
        0.5 * (straight.wheel_left_rad_s + straight.wheel_right_rad_s) * CAL.drive_wheel_radius_m
    )
    k_req = c.config.law.required_curvature(6.0, 0.0)
    k6 = k_req * CAL.slip_factor("4", speed, k_req)  # what the law commands: the map's share in
    dw = speed_difference_required(k6, straight.wheel_left_rad_s, straight.wheel_right_rad_s, CAL)
    eased = dataclasses.replace(
        straight,
        steering_angle_deg=6.0,
        wheel_left_rad_s=straight.wheel_left_rad_s - dw / 2,
        wheel_right_rad_s=straight.wheel_right_rad_s + dw / 2,
    )
    saturated = run(c, [dataclasses.replace(straight, steering_angle_deg=60.0)] * 300)
    assert saturated[-1].pump_h == 1.0
    out = run(c, [eased] * 100, t0=3.0)
    h_ff = pump_feedforward(k6, "4", CAL)
    step = c.config.speed_loop.h_rate_limit_per_s * 0.01
    first = next(i for i, cmd in enumerate(out) if abs(cmd.pump_h - h_ff) < 0.05)
    assert first <= (1.0 - h_ff) / step + 3
    bound = c.config.speed_loop.integral_limit
    assert all(abs(cmd.pump_h - h_ff) <= bound + 1e-9 for cmd in out[first:])


def test_left_right_mirror_and_reverse_convention() -> None:
    def final(m: Measurements) -> Command:
        return run(paper_controller(), [m] * 50)[-1]

    left = final(cruising(CAL, "2", steering_angle_deg=20.0))
    right = final(cruising(CAL, "2", steering_angle_deg=-20.0))
    assert left.pump_h > 0 and right.pump_h == pytest.approx(-left.pump_h)
    assert left.curvature_req_1_m > 0 and left.mode is Mode.TRN_DEFAULT
    # reverse: tracks turning backwards, wheel left -> k_req > 0 but h < 0
    rev = final(cruising(CAL, "R", steering_angle_deg=20.0))
    assert rev.curvature_req_1_m == pytest.approx(left.curvature_req_1_m)
    assert rev.pump_h < 0


def test_hard_link_h_is_the_same_in_every_gear() -> None:
    base = config()
    law = dataclasses.replace(base.law, name="hard-link", hard_link_h_at_lock=1.0)
    hs = []
    for gear in ("1", "2", "3", "4", "R"):
        out = run(paper_controller(law=law), [cruising(CAL, gear, steering_angle_deg=31.0)] * 50)
        hs.append(out[-1].pump_h)
    assert hs == pytest.approx([0.5] * 5)


def test_reset_returns_to_straight() -> None:
    c = paper_controller()
    run(c, [cruising(CAL, "2", steering_angle_deg=20.0)] * 20)
    assert c.mode is Mode.TRN_DEFAULT
    c.reset()
    assert c.mode is Mode.STRAIGHT
    assert run(c, [cruising(CAL, "2")])[0].pump_h == 0.0
