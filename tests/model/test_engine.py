"""The engine dragged below idle stalls to zero, says so, and restarts only when asked."""

from __future__ import annotations

import math

import numpy as np

from hstv_hil.model.params import RPM, VehicleParams
from hstv_hil.model.plant import ActuatorCommand, DriverInput, InitialState, Plant
from hstv_hil.model.state import S, T


def _stall(plant: Plant, gear: str) -> int:
    """Full service brake and full pump at 30 km/h: the tracks lock, the launch clutch and the
    pump drag the engine down. Returns the tick it stalled in."""
    plant.reset(InitialState(speed_m_s=30 / 3.6, gear=gear))
    for k in range(400):
        plant.step(ActuatorCommand(pump_h=1.0), DriverInput(brake=1.0, gear=gear))
        if plant.tick_stats[T.STALLED]:
            return k
    raise AssertionError("the engine did not stall")


def test_stall_stops_the_engine_and_it_does_not_turn_backwards(vehicle: VehicleParams) -> None:
    plant = Plant(vehicle)
    gear = vehicle.gear_for_speed(30 / 3.6)
    k = _stall(plant, gear)
    assert plant.state[S.W_ICE] < vehicle.engine.stall_rpm * RPM
    assert not plant.engine_running and not plant.outputs().engine_running
    speeds = []
    for _ in range(300):  # 3 s more of the same: the pump still pushes, nobody restarts
        out = plant.step(ActuatorCommand(pump_h=1.0), DriverInput(brake=1.0, gear=gear))
        speeds.append(out.engine_rad_s)
        assert out.fuel == 0.0 and not out.engine_running
    assert min(speeds) > -1.0  # held by compression, not driven backwards by the pump
    assert abs(speeds[-1]) < 0.5
    assert k > 0


def test_restart_only_with_the_starter(vehicle: VehicleParams) -> None:
    plant = Plant(vehicle)
    gear = vehicle.gear_for_speed(30 / 3.6)
    _stall(plant, gear)
    for _ in range(100):  # pedal alone does not restart it
        plant.step(ActuatorCommand(), DriverInput(accelerator=0.5, gear="N"))
    assert not plant.engine_running and abs(plant.state[S.W_ICE]) < 0.5
    for _ in range(150):
        plant.step(ActuatorCommand(), DriverInput(gear="N", starter=True))
    assert plant.engine_running
    for _ in range(200):
        plant.step(ActuatorCommand(), DriverInput(gear="N"))
    rpm = plant.state[S.W_ICE] / RPM
    assert plant.engine_running and math.isclose(rpm, vehicle.engine.idle_rpm, rel_tol=0.03)
    assert np.isfinite(plant.state).all()
