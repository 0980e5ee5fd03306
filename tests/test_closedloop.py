"""Plant and controller together, lock-step: physics of the closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hstv_hil.closedloop import (
    ClosedLoop,
    ClosedLoopRun,
    DriverControls,
    calibration_for,
    calibration_from_vehicle,
    calibration_mismatches,
    mismatch_line,
    run_scenario,
)
from hstv_hil.config import CONFIG_ROOTS
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import RPM, VehicleParams, load_vehicle
from hstv_hil.model.plant import InitialState
from hstv_hil.model.state import S
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import Command, Mode
from hstv_hil.verify.envelope import gear_envelope

TICK = 0.01


def closed(
    vehicle: VehicleParams,
    scenario: str,
    controller: str = "paper",
    gyro: bool = True,
    slip_map: bool = True,
) -> ClosedLoopRun:
    config, cal = load_controller(controller)
    if not slip_map:
        cal = dataclasses.replace(cal, slip_map=())
    return run_scenario(vehicle, Controller(config, cal), load_scenario(scenario), gyro=gyro)


def window(run: ClosedLoopRun, t0: float, t1: float) -> slice:
    return slice(round(t0 / TICK), round(t1 / TICK))


@pytest.mark.parametrize("name", ["hstv-18t", "hstv-32t"])
def test_shipped_calibration_matches_the_shipped_vehicle(name: str) -> None:
    """Each vehicle names its calibration; it is the vehicle's own data (what `calibrate`
    writes) with a fitted slip correction, and a mistuned copy is named field by field."""
    vehicle = load_vehicle(name)
    cal = calibration_for(vehicle, load_controller("paper")[0].calibration)
    assert cal.vehicle == name and calibration_mismatches(vehicle, cal) == []
    own = calibration_from_vehicle(vehicle, cal.slip_correction)
    assert dataclasses.replace(own, slip_map=cal.slip_map, fit=cal.fit) == cal
    assert 1.1 < cal.slip_correction < 1.5  # Eq. 13's L/B understates the slip (docs/model.md)
    # the fitted slip map covers every gear that drives, and met its targets when written
    assert [m.gear for m in cal.slip_map] == [*vehicle.forward_gears, "R"]
    assert cal.fit is not None and not cal.fit.forced
    assert cal.fit.grid_max_rel_dev <= cal.fit.grid_tolerance
    assert cal.fit.between_max_rel_dev <= cal.fit.between_tolerance
    assert all(1.0 < c < 1.5 for m in cal.slip_map for c in m.correction)
    wrong = dataclasses.replace(
        cal,
        add_ratio=3.3,
        forward_ratios=cal.forward_ratios[:-1],
        slip_map=tuple(m for m in cal.slip_map if m.gear != vehicle.forward_gears[-1]),
    )
    found = calibration_mismatches(vehicle, wrong)
    assert any(line.startswith("add_ratio: calibration 3.3") for line in found)
    assert any(line.startswith("forward_ratios") for line in found)
    line = mismatch_line(vehicle, wrong)
    assert line is not None and "\n" not in line and name in line


def test_a_vehicle_asking_for_a_derived_calibration_gets_one_from_its_file(
    vehicle: VehicleParams,
) -> None:
    bare = dataclasses.replace(vehicle, calibration="derived")
    cal = calibration_for(bare)
    assert cal.slip_correction == 1.0 and calibration_mismatches(bare, cal) == []


def test_steering_angle_alone_drives_the_s_manoeuvre(vehicle: VehicleParams) -> None:
    """No pump command in the scenario: the controller turns the wheel angle into h. Held
    parts: theoretical curvature (L/B) k_req (Eq. 13, no slip map), left then right, mirror
    images."""
    run = closed(vehicle, "s-manoeuvre-steering", slip_map=False)
    st, ch = run.trajectory.states[1:], run.channels
    _, cal = load_controller("paper")
    k_t = run.trajectory.curvature_theoretical()[1:]
    left, right = window(run, 4.0, 6.0), window(run, 9.0, 11.0)
    k_req = ch["curvature_req_1_m"]
    assert k_req[left].min() > 0 and k_req[right].max() < 0
    np.testing.assert_allclose(k_t[left], cal.slip_ratio * k_req[left], rtol=0.01)
    np.testing.assert_allclose(k_t[right], cal.slip_ratio * k_req[right], rtol=0.01)
    assert st[left, S.WZ].min() > 0.15 and st[right, S.WZ].max() < -0.15
    assert np.mean(st[left, S.WZ]) == pytest.approx(-np.mean(st[right, S.WZ]), rel=0.01)
    modes = ch["mode"][window(run, 0.0, 16.0)]
    assert set(modes[window(run, 0.0, 2.0)]) == {Mode.STRAIGHT}
    assert set(modes[left]) == {Mode.TRN_DEFAULT}
    assert set(modes[window(run, 13.0, 16.0)]) == {Mode.STRAIGHT}
    assert abs(st[-1, S.THETA]) < 0.02 and abs(st[-1, S.WZ]) < 1e-3  # straight again


def test_radius_does_not_change_with_the_gear(vehicle: VehicleParams) -> None:
    """A held angle through 2 -> 3 -> 4: the controller keeps the theoretical curvature at
    (L/B) k_req in every gear (Eq. 13 alone), and with the slip map the actual curvature at
    k_req; the hard link's changes with i_GB (Eq. 2)."""
    paper = closed(vehicle, "gear-change-steering", slip_map=False)
    mapped = closed(vehicle, "gear-change-steering")
    hard = closed(vehicle, "gear-change-steering", "hard-link")
    ends = [window(paper, t - 1.0, t) for t in (10.0, 20.0, 30.0)]  # end of each gear
    k_req = paper.channels["curvature_req_1_m"][ends[0]].mean()
    _, cal = load_controller("paper")
    for w, gear in zip(ends, "234", strict=True):
        k_t = paper.trajectory.curvature_theoretical()[1:][w].mean()
        assert k_t == pytest.approx(cal.slip_ratio * k_req, rel=0.01)
        error = abs(mapped.trajectory.curvature_actual()[1:][w].mean() / k_req - 1)
        speed = float(np.hypot(*mapped.trajectory.states[1:][w][:, [S.VX, S.VY]].T).mean())
        # every gear's turn is inside its map's envelope (4th: 0.37 g of its 0.42 g)
        assert gear_envelope(vehicle, cal, gear, 0.1).inside(speed, k_req)
        assert error <= 0.03
    k_hard = [hard.trajectory.curvature_theoretical()[1:][w].mean() for w in ends]
    # same h, so k_t proportional to i_GB: 2.9 : 1.85 : 1.18
    assert k_hard[0] / k_hard[2] == pytest.approx(2.9 / 1.18, rel=0.03)


def test_reverse_steers_like_a_car(vehicle: VehicleParams) -> None:
    """Wheel left while reversing: the nose swings right (yaw rate < 0) and the path's
    curvature is positive, as going forwards; the inner loop makes Eq. 13's (L/B) k_cmd, and
    the slip map's R table makes the actual curvature the required one."""
    run = closed(vehicle, "reverse-steering")
    st = run.trajectory.states[1:]
    held = window(run, 8.0, 12.0)
    assert st[held, S.VX].max() < -1.0
    assert st[held, S.WZ].max() < -0.02
    assert run.trajectory.curvature_actual()[1:][held].min() > 0
    _, cal = load_controller("paper")
    k_req = run.channels["curvature_req_1_m"][held]
    k_cmd = run.channels["curvature_cmd_1_m"][held]
    k_t = run.trajectory.curvature_theoretical()[1:][held]
    np.testing.assert_allclose(k_t, cal.slip_ratio * k_cmd, rtol=0.01)
    assert np.all(k_cmd > 1.2 * k_req)  # the R map's correction, not Eq. 13 alone
    k_actual = run.trajectory.curvature_actual()[1:][held]
    assert abs(k_actual.mean() / k_req.mean() - 1) <= 0.03


def test_pivot_turn_through_the_controller(vehicle: VehicleParams) -> None:
    run = closed(vehicle, "pivot-turn-steering", "curvature-feedback")
    st, ch = run.trajectory.states[1:], run.channels
    pivot = window(run, 5.0, 10.0)
    assert set(ch["mode"][pivot]) == {Mode.TRN_B2}
    assert ch["gearbox_brake_cmd"][pivot].all()
    assert np.abs(st[pivot, S.VX]).max() < 0.01
    # yaw-rate demand at 30 deg: deflection (28/58) x 0.5 rad/s; the gyro loop holds it
    demand = (30.0 - 2.0) / 58.0 * 0.5
    np.testing.assert_allclose(st[pivot, S.WZ], demand, rtol=0.02)
    assert ch["mode"][-1] == Mode.STRAIGHT and not ch["gearbox_brake_cmd"][-1]


def test_curvature_feedback_makes_the_angle_mean_the_actual_curvature(
    vehicle: VehicleParams,
) -> None:
    """Eq. 13 alone (no slip map) falls short; the gyro loop, the constant slip correction
    and the slip map each bring the held part of the turn to k_req, the map without a gyro."""
    eq13 = closed(vehicle, "s-manoeuvre-steering", slip_map=False)
    fb = closed(vehicle, "s-manoeuvre-steering", "curvature-feedback", slip_map=False)
    constant = closed(vehicle, "s-manoeuvre-steering", "curvature-feedback", False, False)
    mapped = closed(vehicle, "s-manoeuvre-steering", gyro=False)
    held = window(eq13, 5.0, 6.0)
    k_req = eq13.channels["curvature_req_1_m"][held]

    def error(run: ClosedLoopRun) -> float:
        k_actual = run.trajectory.curvature_actual()[1:][held]
        return float(np.abs(k_actual / k_req - 1).max())

    assert error(eq13) > 0.15  # Eq. 13's L/B underestimates the slip
    assert error(fb) <= 0.02
    # without a gyro nothing is observed: the correction stays the calibration's constant
    # slip correction, a feed-forward that brings the turn closer to k_req than Eq. 13 alone
    _, cal = load_controller("curvature-feedback")
    assert set(constant.channels["correction"]) == {cal.slip_correction}
    assert error(constant) < 0.5 * error(eq13) and error(constant) < 0.1
    # the slip map follows speed and curvature: the paper's law with it, no gyro, within 3 %
    assert error(mapped) <= 0.03
    assert len(set(mapped.channels["correction"][held])) > 1  # looked up, not one constant


SCENARIOS = sorted({p.stem for r in CONFIG_ROOTS for p in (r / "scenarios").glob("*.toml")})


@pytest.mark.parametrize("gyro", [True, False])
@pytest.mark.parametrize("name", [n for n in SCENARIOS if not load_scenario(n).channels.pump_h])
def test_healthy_runs_never_enter_emergency(vehicle: VehicleParams, name: str, gyro: bool) -> None:
    """Every shipped scenario the controller can drive (steering, pivot, reverse, gear
    changes, full braking): no false fault."""
    run = closed(vehicle, name, "curvature-feedback", gyro=gyro)
    assert Mode.TRN_EMERGENCY not in set(run.channels["mode"])
    assert not run.channels["fault"].any()


def test_closed_loop_is_deterministic(vehicle: VehicleParams) -> None:
    a = closed(vehicle, "s-manoeuvre-steering", "curvature-feedback")
    b = closed(vehicle, "s-manoeuvre-steering", "curvature-feedback")
    np.testing.assert_array_equal(a.trajectory.states, b.trajectory.states)
    for name in a.channels:
        np.testing.assert_array_equal(a.channels[name], b.channels[name])


def test_speed_difference_step_response(vehicle: VehicleParams) -> None:
    """Wheel step 0 -> 30 deg: the drive-wheel speed difference reaches its demand with
    little overshoot and settles quickly (docs/control.md: 8.7 % and 0.38 s on the
    error-controlled plant; 3.9 % on the old fixed step, which damped the hydrostatic
    transient numerically)."""
    run = closed(vehicle, "step-steer-wheel")
    dw, req = run.channels["dw_meas_rad_s"][100:], run.channels["dw_req_rad_s"][100:]
    final = req[-1]
    assert dw.max() / final - 1 < 0.10
    late = np.abs(dw / final - 1) > 0.02
    assert (np.flatnonzero(late)[-1] + 1) * TICK < 0.5


class _StuckAtFullPump:
    def reset(self) -> None:
        pass

    def step(self, m: object, t: float) -> Command:
        return Command(pump_h=1.0)


def test_the_driver_restarts_a_stalled_engine_with_the_starter(vehicle: VehicleParams) -> None:
    loop = ClosedLoop(vehicle, _StuckAtFullPump())
    gear = vehicle.gear_for_speed(30 / 3.6)
    loop.reset(InitialState(speed_m_s=30 / 3.6, gear=gear))
    for _ in range(400):
        loop.tick(DriverControls(brake=1.0, gear=gear))
    assert not loop.plant.engine_running
    loop.controller = Controller(*load_controller("paper"))
    for _ in range(50):
        loop.tick(DriverControls(gear="N", accelerator=0.3))
    assert not loop.plant.engine_running  # the pedal alone does not restart it
    for _ in range(150):
        loop.tick(DriverControls(gear="N", starter=True))
    for _ in range(100):
        loop.tick(DriverControls(gear="N"))
    assert loop.plant.engine_running
    assert loop.plant.state[S.W_ICE] / RPM == pytest.approx(vehicle.engine.idle_rpm, rel=0.03)
