"""The compiled closed loop (model.coupled with the C core) against the tick-by-tick one
(ClosedLoop with the Python controller): the same run bit for bit, states, auxiliaries,
integrator statistics and commands (the diagnostics included), on every shipped steerable
scenario, both vehicles, with and without a gyro, and on steady turns with the slip map."""

from __future__ import annotations

import numpy as np
import pytest

from hstv_hil.closedloop import batch_controller, controller_on, run_timeline
from hstv_hil.control.controller import Controller
from hstv_hil.firmware.build import compiler
from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.verify.curvature import TurnCase, gear_speed, steady_turn
from tests.firmware.test_back_to_back import steerable

try:
    compiler()
    from hstv_hil.firmware.sil import SilController
except Exception as exc:
    pytest.skip(f"skipped: no C compiler / firmware build ({exc})", allow_module_level=True)


def both(vehicle_name: str, controller: str, scenario_name: str, gyro: bool) -> None:
    vehicle = load_vehicle(vehicle_name)
    config, cal = controller_on(vehicle, controller)
    scenario = load_scenario(scenario_name)
    timeline, initial = scenario.driver_timeline(vehicle), scenario.initial_state(vehicle)
    ours = run_timeline(vehicle, Controller(config, cal), timeline, initial, gyro=gyro)
    compiled = run_timeline(vehicle, SilController(config, cal), timeline, initial, gyro=gyro)
    assert ours.commands.shape == (timeline.t_s.shape[0], 8)
    assert not np.isnan(ours.commands).any()
    for name in ("states", "aux", "stats", "commands"):
        a, b = getattr(ours, name), getattr(compiled, name)
        assert np.array_equal(a, b), f"{name}: first row differing {np.argwhere(a != b)[0]}"


@pytest.mark.parametrize("scenario", steerable())
def test_every_steerable_scenario_is_the_same_run_compiled(scenario: str) -> None:
    both("hstv-18t", "curvature-feedback", scenario, gyro=True)


@pytest.mark.parametrize(
    ("vehicle", "controller", "scenario", "gyro"),
    [
        ("hstv-32t", "curvature-feedback", "s-manoeuvre-steering", True),
        ("hstv-32t", "paper", "pivot-turn-steering", False),
        ("hstv-18t", "paper", "s-manoeuvre-steering", False),
    ],
)
def test_the_other_vehicle_and_no_gyro_are_the_same_run_compiled(
    vehicle: str, controller: str, scenario: str, gyro: bool
) -> None:
    both(vehicle, controller, scenario, gyro)


def test_a_steady_turn_on_the_slip_map_gives_the_same_figures_on_either_core() -> None:
    vehicle = load_vehicle("hstv-18t")
    config, cal = controller_on(vehicle, "paper")
    assert cal.slip_map, "the shipped calibration carries the slip map this checks"
    turn = TurnCase(vehicle, config, cal, "2", 20.0, gear_speed(cal, "2", 1600.0), False, 6.0)
    python, c = steady_turn(turn), steady_turn(TurnCase(**{**turn.__dict__, "core": "c"}))
    assert python == c
    assert python.mode_ticks["trn_default"] > 0 and python.correction != 1.0


def test_auto_picks_the_c_core_here_and_an_unknown_core_is_refused() -> None:
    vehicle = load_vehicle("hstv-18t")
    config, cal = controller_on(vehicle, "paper")
    assert isinstance(batch_controller(config, cal, "auto"), SilController)
    assert isinstance(batch_controller(config, cal, "python"), Controller)
    with pytest.raises(Exception, match="core 'fortran': one of auto, c, python"):
        batch_controller(config, cal, "fortran")


def test_a_checked_run_in_chunks_is_the_same_run_and_a_check_can_stop_it() -> None:
    vehicle = load_vehicle("hstv-18t")
    config, cal = controller_on(vehicle, "curvature-feedback")
    scenario = load_scenario("s-manoeuvre-steering")
    timeline, initial = scenario.driver_timeline(vehicle), scenario.initial_state(vehicle)
    whole = run_timeline(vehicle, SilController(config, cal), timeline, initial)
    seen: list[float] = []
    chunked = run_timeline(
        vehicle, SilController(config, cal), timeline, initial, check=seen.append
    )
    assert np.array_equal(whole.states, chunked.states)
    assert np.array_equal(whole.commands, chunked.commands)
    assert seen == pytest.approx(list(np.arange(1, len(seen) + 1) * 1.0))  # every 1 s

    def stop(t: float) -> None:
        if t >= 3.0:
            raise TimeoutError("stop")

    for controller in (SilController(config, cal), Controller(config, cal)):
        with pytest.raises(TimeoutError):
            run_timeline(vehicle, controller, timeline, initial, check=stop)


def test_a_lap_case_gives_the_same_lap_on_either_core() -> None:
    """The automatic driver is Python; the controller behind it the C core or the Python one:
    the same lap to the last figure."""
    from hstv_hil.sweep.cases import run_case

    lap = {"kind": "lap", "course": "slalom", "speed_kmh": 25.0}
    assert run_case({**lap, "core": "c"}) == run_case({**lap, "core": "python"})
