"""Physics checks of the plant against analytic kinematics and steady-state balances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import trapezoid

from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import theoretical_curvature
from hstv_hil.model.state import A, S
from hstv_hil.scenarios.timetable import Channel, Channels, Initial, Scenario
from tests.conftest import run

SCENARIOS = (
    "s-manoeuvre",
    "step-steer",
    "pivot-turn",
    "straight-accel",
    "bang-bang-steer",
    "pivot-breakaway",
    "reverse-at-speed",
    "brake-full-pump",
)


def constant(
    name: str, duration: float, gear: str, speed_kmh: float, **channels: float
) -> Scenario:
    return Scenario(
        name=name,
        duration_s=duration,
        initial=Initial(speed_kmh=speed_kmh, gear=gear),
        channels=Channels(**{k: Channel(t_s=(0.0,), value=(v,)) for k, v in channels.items()}),
    )


@pytest.mark.parametrize("gear", ["R", "1", "2", "3", "4"])
@pytest.mark.parametrize("h", [0.1, 0.3, 0.6])
def test_eq1_radius_from_wheel_speeds_matches_transmission_kinematics(
    vehicle: VehicleParams, gear: str, h: float
) -> None:
    """In steady turning, Eq. 1 on the simulated drive-wheel speeds gives the radius of Eq. 2
    on the engine and sun-wheel speeds (w_SCW = w_m / i_add), with no i_FD: the Willis
    equations of Eq. 8 cancel it (docs/model.md)."""
    i_gb = vehicle.gear_ratio(gear)
    speed_kmh = 150.0 / i_gb * 0.28 * vehicle.running_gear.drive_wheel_radius_m * 3.6
    traj = run(vehicle, constant("turn", 6.0, gear, speed_kmh, accelerator=0.35, pump_h=h))
    last = slice(-50, None)
    wl = traj.aux[last, A.W_DW_L].mean()
    wr = traj.aux[last, A.W_DW_R].mean()
    r_eq1 = 1.0 / theoretical_curvature(wl, wr, vehicle.body.track_gauge_m / 2)
    w_ice = traj.states[last, S.W_ICE].mean()
    assert w_ice == pytest.approx(i_gb * traj.states[last, S.W_CAR].mean(), rel=0.002)  # locked
    w_scw = traj.states[last, S.W_M].mean() / vehicle.hydrostatics.add_ratio
    k = vehicle.transmission.planetary_k
    r_eq2 = (1 + k) * w_ice / (i_gb * w_scw) * vehicle.body.track_gauge_m / 2
    assert r_eq1 == pytest.approx(r_eq2, rel=0.005)
    assert np.sign(traj.states[-1, S.VX]) == np.sign(i_gb)


@pytest.mark.parametrize("h", [0.3, 0.6])
def test_motor_speed_follows_eq3_at_working_displacements(vehicle: VehicleParams, h: float) -> None:
    """Eq. 3: w_m = w_ICE eta_vol,p eta_vol,m (q_p e_p / q_m) / i_PTO. The pressure-driven
    leakage (laminar + case drain) adds a few per cent of loss on top at working pressure."""
    traj = run(vehicle, constant("turn", 6.0, "3", 30.0, accelerator=0.52, pump_h=h))
    last = slice(-50, None)
    hy = vehicle.hydrostatics
    eta = (1 - hy.pump_volumetric_loss) * (1 - hy.motor_volumetric_loss)
    w_ice = traj.states[last, S.W_ICE].mean()
    e_p = traj.states[last, S.E_P].mean()
    eq3 = w_ice * eta * e_p * hy.pump_displacement_cm3 / hy.motor_displacement_cm3 / hy.pto_ratio
    w_m = traj.states[last, S.W_M].mean()
    assert e_p == pytest.approx(h, rel=1e-6)
    assert 0.95 * eq3 < w_m < eq3


def test_straight_with_zero_pump_command_has_no_yaw_and_stays_symmetric(
    vehicle: VehicleParams,
) -> None:
    traj = run(vehicle, constant("straight", 60.0, "3", 30.0, accelerator=0.52))
    st = traj.states
    assert np.abs(st[:, S.THETA]).max() < 1e-9
    assert np.abs(st[:, S.Y]).max() < 1e-6
    assert np.abs(st[:, S.WZ]).max() < 1e-10
    np.testing.assert_allclose(traj.aux[:, A.W_DW_L], traj.aux[:, A.W_DW_R], rtol=1e-12)
    np.testing.assert_allclose(traj.aux[:, A.RZ_LEFT], traj.aux[:, A.RZ_RIGHT], rtol=1e-12)
    assert st[-1, S.X] > 480.0  # ~30 km/h for 60 s


def test_pivot_turn_rotates_about_the_centre_of_mass_at_a_steady_rate(
    vehicle: VehicleParams,
) -> None:
    traj = run(vehicle, "pivot-turn")
    t = traj.t_s
    steady = (t > 4.0) & (t < 10.0)
    st = traj.states
    wz = st[steady, S.WZ]
    assert wz.mean() > 0.2  # positive h turns left
    assert wz.std() < 0.01 * wz.mean()
    assert np.abs(st[:, S.VX]).max() < 0.01
    assert np.abs(st[:, S.VY]).max() < 0.01
    assert math.hypot(st[-1, S.X], st[-1, S.Y]) < 0.05
    wl, wr = traj.aux[steady, A.W_DW_L], traj.aux[steady, A.W_DW_R]
    np.testing.assert_allclose(wl, -wr, rtol=1e-3)
    assert np.abs(st[steady, S.W_CAR]).max() < 1e-3  # gearbox output held by its brake


@pytest.mark.parametrize("gear", ["N", "1", "R"])
def test_vehicle_at_rest_with_no_input_stays_at_rest(vehicle: VehicleParams, gear: str) -> None:
    traj = run(vehicle, constant("rest", 20.0, gear, 0.0))
    assert np.isfinite(traj.states).all() and np.isfinite(traj.aux).all()
    assert np.abs(traj.states[:, [S.VX, S.VY, S.WZ]]).max() < 1e-4  # 0.1 mm/s
    assert np.abs(traj.states[:, [S.X, S.Y]]).max() < 1e-4
    rpm = traj.states[-1, S.W_ICE] * 60 / (2 * math.pi)
    assert rpm == pytest.approx(vehicle.engine.idle_rpm, rel=0.02)


def test_steady_circle_lateral_force_balances_centripetal_force(vehicle: VehicleParams) -> None:
    """Eq. 5 at steady state: m vx wz = sum of lateral contact forces."""
    traj = run(vehicle, "step-steer")
    last = slice(-100, None)
    st = traj.states[last]
    m = vehicle.body.mass_kg
    centripetal = m * st[:, S.VX] * st[:, S.WZ]
    fy = traj.aux[last, A.FY_SUM]
    assert np.abs(st[:, S.WZ]).min() > 0.1
    np.testing.assert_allclose(centripetal, fy, rtol=0.01)
    # and the yaw moment of the contacts vanishes in steady rotation
    assert np.abs(traj.aux[last, A.MZ_CONTACT]).max() < 0.01 * np.abs(fy).max() * 1.0


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_line_pressures_stay_between_charge_and_relief(
    vehicle: VehicleParams, scenario: str
) -> None:
    """Make-up check valves and the relief valves bound the line pressures: never below zero
    (the make-up flow holds the low line near charge pressure) and never more than the relief
    valve's stated override at full flow above its setting."""
    hy = vehicle.hydrostatics
    p = run(vehicle, scenario).states[:, [S.P_PR, S.P_RET]]
    assert p.min() > 0.5 * hy.charge_pressure_pa
    assert p.max() <= hy.relief_pressure_pa + hy.relief_override_pa


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_engine_power_balances_kinetic_energy_and_losses(
    vehicle: VehicleParams, scenario: str
) -> None:
    """Integral of engine (and charge-circuit) power = change of kinetic and fluid energy +
    integral of all dissipation, within 2 % of the energy turned over (engine energy, or the
    kinetic energy dissipated when the vehicle is braked). The powers are sampled per tick, so
    the quadrature of a 10 ms clutch or brake transient limits this check, not the integrator
    (the residual is the same at rtol 1e-5: docs/model.md)."""
    traj = run(vehicle, scenario)
    a, t = traj.aux, traj.t_s
    energy_in = trapezoid(a[:, A.P_ENGINE] + a[:, A.P_CHARGE_NET], t)
    stored = (a[-1, A.E_KINETIC] - a[0, A.E_KINETIC]) + (a[-1, A.E_FLUID] - a[0, A.E_FLUID])
    dissipated = trapezoid(a[:, A.P_DISSIPATED], t)
    assert dissipated > 0
    scale = max(trapezoid(np.abs(a[:, A.P_ENGINE]), t), dissipated)
    assert abs(energy_in - stored - dissipated) < 0.02 * scale


def test_positive_pump_command_turns_left_and_negative_right(vehicle: VehicleParams) -> None:
    left = run(vehicle, constant("l", 5.0, "3", 30.0, accelerator=0.52, pump_h=0.2))
    right = run(vehicle, constant("r", 5.0, "3", 30.0, accelerator=0.52, pump_h=-0.2))
    assert left.states[-1, S.WZ] > 0.05 and left.states[-1, S.Y] > 0
    assert right.states[-1, S.WZ] < -0.05 and right.states[-1, S.Y] < 0


def test_top_speed_and_acceleration_are_plausible(vehicle: VehicleParams) -> None:
    traj = run(vehicle, "straight-accel")
    vmax = traj.states[:, S.VX].max() * 3.6
    assert 60.0 < vmax < 72.0  # design top speed ~70 km/h in 4th
    t_30 = traj.t_s[np.argmax(traj.states[:, S.VX] > 30 / 3.6)]
    assert 4.0 < t_30 < 15.0
    assert abs(traj.states[-1, S.VX]) < 0.01  # braked to a stop
