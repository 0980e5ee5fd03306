"""The engine bounds the pump (AntiStall): |h| <= A(w_e), A linear from 0 at the stopped
speed to 1 at full authority; a stopped engine is a state (h to 0, no fault), a crank
rocking back on compression is not a sensor fault; and a turn in place at idle no longer
stalls the engine (closed loop on both vehicles), where without the limit it does."""

from __future__ import annotations

import dataclasses

import pytest

from hstv_hil.closedloop import controller_on, run_scenario
from hstv_hil.control.controller import AntiStall, Controller
from hstv_hil.model.params import RPM, load_vehicle
from hstv_hil.model.state import S, T
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import Fault, Mode
from tests.control.helpers import calibration, cruising, paper_controller, run


@pytest.mark.parametrize(
    ("w", "a"), [(0.0, 0.0), (45.0, 0.0), (57.5, 0.5), (70.0, 1.0), (300.0, 1.0), (-1.0, 0.0)]
)
def test_the_authority_is_linear_between_stopped_and_full(w: float, a: float) -> None:
    assert AntiStall().authority(w) == pytest.approx(a)
    assert AntiStall().authority(float("nan")) == 1.0  # the fault monitor's to report


def test_a_drooping_engine_caps_h_at_once_and_the_integral_does_not_wind_up() -> None:
    cal = calibration()
    c = paper_controller()
    turning = [cruising(cal, steering_angle_deg=40.0, engine_rad_s=183.0)] * 200
    h_free = run(c, turning)[-1].pump_h
    assert h_free > 0.3
    drooped = [cruising(cal, steering_angle_deg=40.0, engine_rad_s=50.0)] * 100
    commands = run(c, drooped, 2.0)
    cap = AntiStall().authority(50.0)
    assert commands[0].pump_h == pytest.approx(min(h_free, cap))  # no rate limit on a cut
    assert all(abs(cmd.pump_h) <= cap + 1e-12 for cmd in commands)
    assert all(cmd.fault is Fault.NONE for cmd in commands)
    back = run(c, turning[:30], 3.0)  # the engine recovers: h rises at the rate limit only
    step = c.config.speed_loop.h_rate_limit_per_s * 0.01
    assert back[0].pump_h <= cap + step + 1e-12


@pytest.mark.parametrize("w", [0.0, -0.8, -2.0, 30.0])
def test_a_stopped_engine_is_a_state_not_a_fault(w: float) -> None:
    cal = calibration()
    c = paper_controller()
    run(c, [cruising(cal, steering_angle_deg=40.0)] * 100)
    stopped = run(c, [cruising(cal, steering_angle_deg=40.0, engine_rad_s=w)] * 100, 1.0)
    assert all(cmd.fault is Fault.NONE and cmd.mode is not Mode.TRN_EMERGENCY for cmd in stopped)
    assert stopped[-1].pump_h == 0.0 and stopped[-1].curvature_req_1_m == 0.0
    assert c.diagnostics.h_feedback == 0.0


def test_an_engine_turning_backwards_beyond_a_rock_is_out_of_range() -> None:
    cal = calibration()
    c = paper_controller()
    out = run(c, [cruising(cal, engine_rad_s=-5.0)] * 10)
    assert out[-1].mode is Mode.TRN_EMERGENCY and out[-1].fault is Fault.ENGINE_OUT_OF_RANGE


@pytest.mark.parametrize("vehicle_name", ["hstv-18t", "hstv-32t"])
def test_a_turn_in_place_at_idle_no_longer_stalls_the_engine(vehicle_name: str) -> None:
    vehicle = load_vehicle(vehicle_name)
    config, cal = controller_on(vehicle, "paper")
    scenario = load_scenario("anti-stall-pivot")
    limited = run_scenario(vehicle, Controller(config, cal), scenario).trajectory
    off = dataclasses.replace(config, anti_stall=AntiStall(0.001, 0.002))
    unlimited = run_scenario(vehicle, Controller(off, cal), scenario).trajectory
    stall = vehicle.engine.stall_rpm * RPM
    assert limited.states[:, S.W_ICE].min() > stall and not limited.stats[:, T.STALLED].any()
    assert unlimited.stats[:, T.STALLED].any()
    turned = abs(limited.states[-1, S.THETA] - limited.states[0, S.THETA])
    assert turned > 10 * abs(unlimited.states[-1, S.THETA] - unlimited.states[0, S.THETA])


@pytest.mark.parametrize("drive", [0, 12, 72])
def test_generated_drives_that_stalled_or_latched_no_longer_latch(drive: int) -> None:
    """Drives 0, 12, 72 of `verify stage1 --random 90 --random-vehicles 90` stalled the
    engine and then latched trn_emergency on engine_out_of_range (0 and 72) or stalled (12)."""
    from hstv_hil.verify.stage1 import random_cases

    case = random_cases(90, 0, None, 90)[drive]
    vehicle, scenario = case.build()
    config, cal = controller_on(vehicle, case.controller)
    run = run_scenario(vehicle, Controller(config, cal), scenario)
    assert not (run.channels["mode"] == Mode.TRN_EMERGENCY).any()
    assert run.trajectory.states[:, S.W_ICE].min() > config.faults.engine_speed_min_rad_s
