"""Back-to-back: the C core and the Python controller, fed the same measurements every tick
(the Python one closes the loop; the C one shadows it), give the same commands: identical
mode and fault sequences, identical gearbox brake, and h and k_req bit-identical (the C code
keeps Python's order of operations and min/max tie rules; IEEE doubles, no fast-math, no
contraction). Every shipped steerable scenario on both vehicles, every controller config, and
sensor faults of every kind."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from hstv_hil.canbus.inject import Injector, InjectRule
from hstv_hil.closedloop import controller_on, run_scenario
from hstv_hil.config import CONFIG_ROOTS
from hstv_hil.control.controller import Controller
from hstv_hil.firmware.build import compiler
from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import Command, Measurements

try:
    compiler()
    from hstv_hil.firmware.sil import SilController
except Exception as exc:
    pytest.skip(f"skipped: no C compiler / firmware build ({exc})", allow_module_level=True)

Perturb = Callable[[Measurements, float], Measurements]


class Shadow:
    """Python controller in the loop, the C core fed the same inputs; both commands kept."""

    def __init__(self, py: Controller, c: SilController, perturb: Perturb | None = None):
        self.py, self.c, self.perturb = py, c, perturb
        self.pairs: list[tuple[Command, Command]] = []

    def reset(self) -> None:
        self.py.reset()
        self.c.reset()

    def step(self, m: Measurements, t: float) -> Command:
        if self.perturb is not None:
            m = self.perturb(m, t)
        ours = self.py.step(m, t)
        self.pairs.append((ours, self.c.step(m, t)))
        return ours


def steerable() -> list[str]:
    names = sorted(p.stem for p in (CONFIG_ROOTS[0] / "scenarios").glob("*.toml"))
    return [n for n in names if load_scenario(n).channels.steering_deg is not None]


def assert_identical(pairs: list[tuple[Command, Command]]) -> None:
    assert pairs
    for tick, (py, c) in enumerate(pairs):
        assert (py.mode, py.fault, py.gearbox_brake) == (c.mode, c.fault, c.gearbox_brake), tick
        # bit for bit (NaN never appears in a command)
        assert py.pump_h == c.pump_h and math.copysign(1, py.pump_h) == math.copysign(
            1, c.pump_h
        ), (
            tick,
            py.pump_h,
            c.pump_h,
        )
        assert py.curvature_req_1_m == c.curvature_req_1_m, tick


def run_shadow(
    vehicle: str, scenario: str, controller: str = "paper", perturb: Perturb | None = None
) -> list[tuple[Command, Command]]:
    v = load_vehicle(vehicle)
    config, cal = controller_on(v, controller)
    shadow = Shadow(Controller(config, cal), SilController(config, cal), perturb)
    run_scenario(v, shadow, load_scenario(scenario))
    return shadow.pairs


@pytest.mark.parametrize("vehicle", ["hstv-18t", "hstv-32t"])
def test_every_steerable_scenario_on_both_vehicles(vehicle: str) -> None:
    for scenario in steerable():
        assert_identical(run_shadow(vehicle, scenario))


@pytest.mark.parametrize(
    "controller", sorted(p.stem for p in (CONFIG_ROOTS[0] / "controller").glob("*.toml"))
)
def test_every_controller_config(controller: str) -> None:
    pairs = run_shadow("hstv-18t", "s-manoeuvre-steering", controller)
    assert_identical(pairs)
    assert_identical(run_shadow("hstv-18t", "pivot-turn-steering", controller))


def injected(rule: InjectRule) -> Perturb:
    injector = Injector([rule], {})
    return injector.sensors


def out_of_range(m: Measurements, t: float) -> Measurements:
    return dataclasses.replace(m, wheel_left_rad_s=500.0) if 1.0 <= t < 1.5 else m


def not_a_number(m: Measurements, t: float) -> Measurements:
    return dataclasses.replace(m, engine_rad_s=math.nan) if 1.0 <= t < 1.2 else m


def unknown_gear(m: Measurements, t: float) -> Measurements:
    return dataclasses.replace(m, gear="9") if 1.0 <= t < 1.5 else m


def implausible(m: Measurements, t: float) -> Measurements:
    return (
        dataclasses.replace(m, wheel_right_rad_s=m.wheel_left_rad_s + 40.0) if 1.0 <= t < 1.6 else m
    )


FAULTS: dict[str, Perturb] = {
    "stuck-left": injected(InjectRule(kind="stuck_sensor", sensor="wheel_left", start_s=0.9)),
    "dead-right": injected(
        InjectRule(kind="dead_sensor", sensor="wheel_right", start_s=1.0, end_s=1.3)
    ),
    "dead-engine": injected(
        InjectRule(kind="dead_sensor", sensor="engine", start_s=1.0, end_s=1.3)
    ),
    "out-of-range": out_of_range,
    "not-a-number": not_a_number,
    "unknown-gear": unknown_gear,
    "implausible": implausible,
}


def test_every_sensor_fault_case_of_the_acceptance_suite() -> None:
    """The suite's cases with sensor faults (the frame cases need a bus: there the C task and
    the Python ECU are compared record for record, tests/verify/test_acceptance.py)."""
    from hstv_hil.verify.acceptance.suite import load_suite

    suite, _ = load_suite("ecu-acceptance")
    cases = [c for c in suite.case if c.faults and c.needs != "frames"]
    assert len(cases) >= 8
    v = load_vehicle("hstv-18t")
    config, cal = controller_on(v, "paper")
    for case in cases:
        shadow = Shadow(
            Controller(config, cal), SilController(config, cal), Injector(case.faults, {}).sensors
        )
        run_scenario(v, shadow, case.load_scenario())
        assert_identical(shadow.pairs)
        assert any(py.fault.value for py, _ in shadow.pairs) == (
            case.name != "fault-short-glitch-debounced"
        ), case.name


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_every_sensor_fault_and_its_recovery(fault: str) -> None:
    pairs = run_shadow("hstv-18t", "step-steer-wheel", perturb=FAULTS[fault])
    assert_identical(pairs)
    assert any(py.fault.value for py, _ in pairs), "the case must reach trn_emergency"
    modes = np.array([int(py.mode) for py, _ in pairs])
    assert 3 in modes
