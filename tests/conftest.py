from __future__ import annotations

import pytest

from hstv_hil.closedloop import run_open_loop
from hstv_hil.model.params import VehicleParams, load_vehicle
from hstv_hil.model.plant import REAL_TIME, IntegratorSettings, Trajectory
from hstv_hil.scenarios.timetable import Scenario, load_scenario


def pytest_configure(config: pytest.Config) -> None:
    """Compile the plant's kernels once, here, before xdist starts its workers: on a fresh
    machine (an empty numba cache) every worker and every `hstv-hil` subprocess would
    compile them at the same time, and the tests that time an ECU on the wall clock would
    run beside that (cold-cache CI: remote tests saw answers 25 ms late)."""
    if hasattr(config, "workerinput"):  # a worker: the controller has compiled them
        return
    run_open_loop(load_vehicle("hstv-18t"), load_scenario("step-steer"), REAL_TIME)


@pytest.fixture(scope="session")
def vehicle() -> VehicleParams:
    return load_vehicle("hstv-18t")


@pytest.fixture(scope="session")
def vehicle32() -> VehicleParams:
    return load_vehicle("hstv-32t")


def run(
    vehicle: VehicleParams,
    scenario: Scenario | str,
    integrator: IntegratorSettings = REAL_TIME,
) -> Trajectory:
    """An open-loop scenario as a user runs it (tick by tick: its speed keeper needs the
    vehicle's speed)."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return run_open_loop(vehicle, sc, integrator)
