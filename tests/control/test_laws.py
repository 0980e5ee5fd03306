"""The steering laws (Eq. 12 and variants) and the chain of Eqs. 13-16."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hstv_hil.config import ConfigError
from hstv_hil.control.laws import SteeringLaw, pump_feedforward, speed_difference_required
from tests.control.helpers import calibration

CAL = calibration()
LINEAR = SteeringLaw(name="linear", alpha_max_deg=60.0, dead_zone_deg=2.0, k_max_1_m=0.1)


def law(name: str, **kw: object) -> SteeringLaw:
    return dataclasses.replace(LINEAR, name=name, **kw)  # type: ignore[arg-type]


def test_eq12_linear_dead_zone_and_limits() -> None:
    assert LINEAR.required_curvature(0.0, 5.0) == 0.0
    assert LINEAR.required_curvature(2.0, 5.0) == 0.0  # alpha <= alpha_dz
    assert LINEAR.required_curvature(-1.9, 5.0) == 0.0
    assert LINEAR.required_curvature(31.0, 5.0) == pytest.approx(0.05)  # half way
    assert LINEAR.required_curvature(60.0, 5.0) == pytest.approx(0.1)
    assert LINEAR.required_curvature(90.0, 5.0) == pytest.approx(0.1)  # beyond alpha_max
    assert LINEAR.required_curvature(-31.0, 5.0) == pytest.approx(-0.05)  # right


@pytest.mark.parametrize("ratio", [1.0, 2.0, 4.0])
def test_progressive_law_steering_ratio_falls_with_angle(ratio: float) -> None:
    p = law("progressive", centre_to_lock_ratio=ratio)
    alphas = np.linspace(2.0, 60.0, 2001)
    k = np.array([p.required_curvature(a, 5.0) for a in alphas])
    assert k[0] == 0.0 and k[-1] == pytest.approx(0.1)
    slope = np.diff(k) / np.diff(alphas)  # dk/dalpha = 1 / steering ratio
    assert np.all(slope > 0)
    assert np.all(np.diff(slope) >= -1e-12)  # the steering ratio never rises with angle
    assert slope[-1] / slope[0] == pytest.approx(ratio, rel=1e-2)


def test_speed_limited_law_keeps_lateral_acceleration() -> None:
    s = law("speed-limited", lateral_accel_max_m_s2=2.94)
    assert s.required_curvature(60.0, 2.0) == pytest.approx(0.1)  # slow: k_max
    for v in (6.0, 10.0, 15.0):
        k = s.required_curvature(60.0, v)
        assert k * v * v == pytest.approx(2.94)
        assert s.required_curvature(31.0, v) == pytest.approx(k / 2)


def test_hard_link_gives_h_not_curvature() -> None:
    h = law("hard-link", hard_link_h_at_lock=0.8)
    assert h.required_curvature(60.0, 5.0) == 0.0
    assert h.hard_link_pump(31.0) == pytest.approx(0.4)
    assert h.hard_link_pump(-60.0) == pytest.approx(-0.8)
    with pytest.raises(ConfigError):
        h.inverse(0.01, 0.0)


@pytest.mark.parametrize("name", ["linear", "progressive", "speed-limited"])
def test_inverse_round_trips(name: str) -> None:
    lw = law(name)
    for k in (0.004, -0.02, 0.05):
        assert lw.required_curvature(lw.inverse(k, 6.0), 6.0) == pytest.approx(k, rel=1e-9)
    with pytest.raises(ConfigError, match="beyond this law's reach"):
        lw.inverse(0.11, 6.0)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("name", "bicycle", "must be one of"),
        ("dead_zone_deg", 60.0, "must be < alpha_max_deg"),
    ],
)
def test_bad_law_config_is_rejected(field: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        dataclasses.replace(LINEAR, **{field: value})  # type: ignore[arg-type]


@pytest.mark.parametrize("gear", ["R", "1", "2", "3", "4"])
def test_eq15_equals_eq14_through_the_transmission_kinematics(gear: str) -> None:
    """Eq. 15's h, put through Eq. 3 (pump -> motor) and Eq. 8 (planetaries), yields exactly
    Eq. 14's speed difference at the wheel speeds of that gear: Eq. 15 is Eq. 14 solved for
    the pump with the engine speed cancelled."""
    w_engine = 190.0
    w_mean = 0.5 * CAL.wheel_speed_sum_per_carrier * w_engine / CAL.gear_ratios[gear]
    for k_req in (0.005, -0.03):
        h = pump_feedforward(k_req, gear, CAL)
        dw_from_h = h * CAL.speed_difference_per_h(w_engine)
        assert dw_from_h == pytest.approx(speed_difference_required(k_req, w_mean, w_mean, CAL))
        # Eq. 13/14 back through Eq. 1: the theoretical curvature is (L/B) k_req
        w1, w2 = w_mean - dw_from_h / 2, w_mean + dw_from_h / 2
        k_t = (w2 - w1) / (w2 + w1) * 2 / CAL.track_gauge_m
        assert k_t == pytest.approx(CAL.slip_ratio * k_req)


def test_sign_conventions_left_right_and_reverse() -> None:
    """Positive k (wheel left) -> positive h forwards (right track faster); in reverse the
    same k gives negative h (car convention: body-frame curvature keeps the wheel's sign)."""
    assert pump_feedforward(0.01, "2", CAL) > 0
    assert pump_feedforward(-0.01, "2", CAL) < 0
    assert pump_feedforward(0.01, "R", CAL) == pytest.approx(-pump_feedforward(0.01, "1", CAL))
    assert pump_feedforward(0.01, "N", CAL) == 0.0
    assert speed_difference_required(0.01, -10.0, -10.0, CAL) < 0  # backwards
