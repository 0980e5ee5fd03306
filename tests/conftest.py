from __future__ import annotations

import pytest

from hstv_hil.model.params import VehicleParams, load_vehicle
from hstv_hil.model.plant import Trajectory, initial_state_vector, simulate
from hstv_hil.scenarios.timetable import Scenario, load_scenario, step_inputs


@pytest.fixture(scope="session")
def vehicle() -> VehicleParams:
    return load_vehicle("hstv-18t")


def run(vehicle: VehicleParams, scenario: Scenario | str, dt: float = 0.01) -> Trajectory:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    x0 = initial_state_vector(vehicle, sc.initial_state())
    return simulate(vehicle, x0, step_inputs(sc.tick_inputs(vehicle), dt), dt)
