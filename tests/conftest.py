from __future__ import annotations

import pytest

from hstv_hil.closedloop import batch_controller, controller_on, run_open_loop, run_timeline
from hstv_hil.config import ConfigError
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
    vehicle = load_vehicle("hstv-18t")
    run_open_loop(vehicle, load_scenario("step-steer"), REAL_TIME)
    try:  # the C core and the compiled closed loop (model.coupled), where a compiler is
        core = batch_controller(*controller_on(vehicle, "paper"), core="c")
    except ConfigError:
        return
    scenario = load_scenario("s-manoeuvre-steering")
    timeline = scenario.driver_timeline(vehicle).truncated(10)
    run_timeline(vehicle, core, timeline, scenario.initial_state(vehicle))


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
