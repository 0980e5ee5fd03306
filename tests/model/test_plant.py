from __future__ import annotations

import numpy as np
import pytest

from hstv_hil.config import ConfigError
from hstv_hil.model import _kernels
from hstv_hil.model.params import KernelParams, VehicleParams, pack, to_kernel
from hstv_hil.model.plant import (
    ActuatorCommand,
    DriverInput,
    InitialState,
    IntegratorSettings,
    Plant,
    simulate,
)
from hstv_hil.model.state import S
from hstv_hil.scenarios.timetable import load_scenario
from tests.conftest import run


def test_pack_unpack_round_trip(vehicle: VehicleParams) -> None:
    kp = to_kernel(vehicle)
    back = _kernels.unpack(pack(kp))
    for name in KernelParams._fields:
        np.testing.assert_array_equal(getattr(back, name), getattr(kp, name), err_msg=name)


def test_plant_steps_bit_identical_to_batch(vehicle: VehicleParams) -> None:
    """Deterministic: ticking the Plant and replaying its recorded inputs in batch (numba)
    give the same states, bit for bit."""
    sc = load_scenario("s-manoeuvre")
    driven = run(vehicle, sc)
    traj = simulate(vehicle, driven.states[0], driven.inputs, replay_engine=True)
    np.testing.assert_array_equal(traj.states, driven.states)
    np.testing.assert_array_equal(traj.stats, driven.stats)
    plant = Plant(vehicle)
    plant.reset(sc.initial_state(vehicle))
    for k in range(driven.inputs.shape[0]):
        plant.set_input_vector(driven.inputs[k])
        plant.advance()
    out = plant.outputs()
    np.testing.assert_array_equal(plant.state, traj.states[-1])
    assert out.t_s == pytest.approx(sc.duration_s)
    assert len(out.contact_fz_n) == 2 * vehicle.body.road_wheels_per_side
    assert sum(out.contact_fz_n) == pytest.approx(vehicle.body.mass_kg * 9.80665, rel=1e-9)
    assert out.vx_m_s == traj.states[-1, S.VX] and out.engine_running


def test_plant_rejects_unknown_gear_and_bad_dt(vehicle: VehicleParams) -> None:
    plant = Plant(vehicle)
    with pytest.raises(ConfigError, match="gear '7'"):
        plant.step(ActuatorCommand(), DriverInput(gear="7"))
    with pytest.raises(ConfigError, match="dt"):
        Plant(vehicle, dt_s=0.0)
    with pytest.raises(ConfigError, match="rtol"):
        IntegratorSettings(rtol=-1.0)


def test_reset_restores_initial_conditions(vehicle: VehicleParams) -> None:
    plant = Plant(vehicle)
    out0 = plant.reset(InitialState(speed_m_s=5.0, gear="2"))
    for _ in range(100):
        plant.step(ActuatorCommand(pump_h=0.3), DriverInput(accelerator=0.5, gear="2"))
    again = plant.reset(InitialState(speed_m_s=5.0, gear="2"))
    assert again == out0
