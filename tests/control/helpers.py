"""Synthetic measurements for driving the controller without a plant."""

from __future__ import annotations

import dataclasses

from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig, load_controller
from hstv_hil.signals import Command, Measurements

TICK = 0.01


def paper_controller(**replace: object) -> Controller:
    config, cal = load_controller("paper")
    return Controller(dataclasses.replace(config, **replace), cal)


def calibration() -> Calibration:
    return load_controller("paper")[1]


def config() -> ControllerConfig:
    return load_controller("paper")[0]


def cruising(
    cal: Calibration, gear: str = "3", engine_rad_s: float = 183.0, **kw: object
) -> Measurements:
    """Straight running without slip in a gear at an engine speed (consistent wheel speeds)."""
    w = 0.5 * cal.wheel_speed_sum_per_carrier * engine_rad_s / cal.gear_ratios[gear]
    fields = {
        "gear": gear,
        "accelerator": 0.5,
        "wheel_left_rad_s": w,
        "wheel_right_rad_s": w,
        "engine_rad_s": engine_rad_s,
    }
    fields.update(kw)
    return Measurements(**fields)  # type: ignore[arg-type]


def run(controller: Controller, samples: list[Measurements], t0: float = 0.0) -> list[Command]:
    return [controller.step(m, t0 + i * TICK) for i, m in enumerate(samples)]
