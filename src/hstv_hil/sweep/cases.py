"""What one sweep case runs, and the metrics it gives (module-level: dask ships them).

A case is a flat table: its ``kind``, the kind's own fields, the files it runs with
(``vehicle``, ``controller``, ``calibration``: a file, "derived" = from the case's own
vehicle, or "" = the one the files name), and overrides of any vehicle, soil,
controller or scenario field by dotted name:

- ``vehicle.<table>.<field>``, e.g. ``vehicle.body.mass_kg`` (``soil.<field>`` is short for
  ``vehicle.soil.<field>``), applied to the vehicle file before it is built, so every check
  of a vehicle file applies;
- ``controller.<table>.<field>``, e.g. ``controller.law.k_max_1_m``, on the controller file;
- ``scenario.<field>...``, on the scenario file (kind ``scenario``).

Kinds:

- ``steady-turn`` (``verify curvature``'s turn): ``gear``, the speed as ``engine_rpm`` (the
  gear's rolling speed at it) or ``speed_kmh``, the turn as ``k_req_1_m`` (the law's angle
  for it) or ``steering_deg``, ``duration_s`` (20), ``gyro`` (true). Metrics from the last
  second: the curvatures, ``k_rel_err`` = k_actual / k_req - 1, speed, correction; over the
  run: peak |a_y|, peak line pressure, ticks in each mode, faulted ticks.
- ``scenario``: a steering scenario through the controller (``scenario``, ``gyro``):
  peaks, final speed, the path's deviation from the path k_req asks for, modes, faults.
- ``lap``: a course (``course``) entered at ``speed_kmh`` by the automatic driver
  (``driver``, ``seed``): lap time, penalties, clean, the handling measures.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hstv_hil.closedloop import (
    ClosedLoopRun,
    batch_controller,
    calibration_for,
    run_driven,
    run_scenario,
    run_timeline,
)
from hstv_hil.config import ConfigError, build, read_toml, resolve, with_overrides
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.control.laws import LAW_ONLY
from hstv_hil.model.coupled import F
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState, actual_curvature
from hstv_hil.model.state import A, S
from hstv_hil.race.driver import load_driver
from hstv_hil.race.limit import at_speed, is_clean
from hstv_hil.race.runner import run_stint
from hstv_hil.race.timing import LapResult
from hstv_hil.scenarios.course import Course, load_course
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, Scenario
from hstv_hil.signals import Fault, Mode
from hstv_hil.verify.curvature import TurnCase, steady_turn, turn_timeline
from hstv_hil.verify.envelope import gear_speed

MODES = tuple(m.name.lower() for m in Mode)
Check = Callable[[float], None] | None  # called with the simulated time; raises to stop
_COMMON = {
    "kind": "",
    "vehicle": "hstv-18t",
    "controller": "paper",
    "calibration": "",
    "gyro": True,
}
FIELDS: dict[str, dict[str, Any]] = {
    "steady-turn": {
        **_COMMON,
        "gear": "3",
        "engine_rpm": None,
        "speed_kmh": None,
        "k_req_1_m": None,
        "steering_deg": None,
        "duration_s": 20.0,
        "core": "auto",
    },
    "scenario": {**_COMMON, "scenario": "s-manoeuvre-steering", "core": "auto"},
    "lap": {
        **_COMMON,
        "course": "double-lane-change",
        "speed_kmh": 30.0,
        "seed": 0,
        "driver": "auto",
        "core": "auto",
    },
}
_RUN_METRICS = (
    "lateral_accel_max_m_s2",
    "pressure_max_pa",
    "fault_ticks",
    *(f"ticks_{m}" for m in MODES),
)
METRICS: dict[str, tuple[str, ...]] = {
    "steady-turn": (
        "k_req_1_m",
        "k_cmd_1_m",
        "k_actual_1_m",
        "k_theoretical_1_m",
        "k_rel_err",
        "speed_m_s",
        "correction",
        "steady",
        "h_final",
        *_RUN_METRICS,
    ),
    "scenario": (
        "yaw_rate_max_rad_s",
        "speed_final_kmh",
        "path_deviation_max_m",
        "curvature_rms_err_1_m",
        "h_abs_max",
        *_RUN_METRICS,
    ),
    "lap": (
        "finished",
        "clean",
        "lap_time_s",
        "total_s",
        "cones_hit",
        "gates_missed",
        "off_course_s",
        "penalty_s",
        "path_deviation_rms_m",
        "path_deviation_max_m",
        "steering_reversals_per_min",
        "steering_rate_rms_deg_s",
        "lateral_accel_peak_m_s2",
        "mean_speed_kmh",
    ),
}
BOOL_METRICS = frozenset({"steady", "finished", "clean"})
KINDS = tuple(FIELDS)
PREFIXES = ("vehicle.", "soil.", "controller.", "scenario.")


@functools.lru_cache(maxsize=64)
def _table(kind: str, name: str) -> dict[str, Any]:
    return read_toml(resolve(kind, name))


def _overridden(table: dict[str, Any], overrides: dict[str, Any], where: str) -> dict[str, Any]:
    """``with_overrides`` for a case's dotted names (the first part names the file)."""
    return with_overrides(table, {k.split(".", 1)[1]: v for k, v in overrides.items()}, where)


def _split(case: dict[str, Any], prefix: str) -> dict[str, Any]:
    return {k: v for k, v in case.items() if k.startswith(prefix)}


def vehicle_of(case: dict[str, Any]) -> VehicleParams:
    overrides = _split(case, "vehicle.") | {
        "vehicle." + k: v for k, v in case.items() if k.startswith("soil.")
    }
    path = str(resolve("vehicle", case["vehicle"]))
    table = _overridden(_table("vehicle", case["vehicle"]), overrides, path)
    return build(VehicleParams, table, path)


def controller_of(case: dict[str, Any]) -> ControllerConfig:
    path = str(resolve("controller", case["controller"]))
    table = _overridden(_table("controller", case["controller"]), _split(case, "controller."), path)
    return build(ControllerConfig, table, path)


def _scenario_of(case: dict[str, Any]) -> Scenario:
    path = str(resolve("scenarios", case["scenario"]))
    table = _overridden(_table("scenarios", case["scenario"]), _split(case, "scenario."), path)
    scenario = build(Scenario, table, path)
    if not scenario.needs_controller:
        raise ConfigError(f"scenario {scenario.name!r} scripts the pump: a sweep case steers")
    return scenario


def field_value(case: dict[str, Any], name: str, where: str) -> Any:
    """A field of the case as a case reads it: set in the case, else its kind's default, else
    (a ``vehicle.`` / ``soil.`` / ``controller.`` name) from the case's file with the case's
    overrides applied: the vehicle's own mass where the mass is not varied."""
    if name in case:
        return case[name]
    kind = FIELDS[case["kind"]]
    if name in kind:
        return kind[name]
    full = {**kind, **case}
    if name.startswith(("vehicle.", "soil.")):
        file, dotted = "vehicle", name if name.startswith("vehicle.") else "vehicle." + name
        overrides = _split(full, "vehicle.") | {
            "vehicle." + k: v for k, v in full.items() if k.startswith("soil.")
        }
    elif name.startswith("controller."):
        file, dotted, overrides = "controller", name, _split(full, "controller.")
    else:
        raise ConfigError(
            f"{where}: {name}: not a field of a {case['kind']} case nor a dotted name"
        )
    value: Any = _overridden(_table(file, full[file]), overrides, where)
    for key in dotted.split(".")[1:]:
        if not isinstance(value, dict) or key not in value:
            raise ConfigError(f"{where}: {name}: the {file} file {full[file]!r} has no such field")
        value = value[key]
    return value


def check_law_fields(case: dict[str, Any], where: str) -> None:
    """A law parameter the case's law ignores would give identical cases: refused."""
    law = field_value(case, "controller.law.name", where)
    for name in case:
        param = name.removeprefix("controller.law.")
        if param in LAW_ONLY and LAW_ONLY[param] != law:
            raise ConfigError(
                f"{where}: {name}: only the {LAW_ONLY[param]} law reads it, and this case's "
                f'law is {law} (give it only with that law: when = "...")'
            )


def check_case(case: dict[str, Any], metrics: tuple[str, ...], where: str) -> None:
    """Before any case runs: the kind's fields known, the metrics its own, the files built."""
    kind = case["kind"]
    unknown = [k for k in case if k not in FIELDS[kind] and not k.startswith(PREFIXES)]
    if unknown:
        raise ConfigError(
            f"{where}: {unknown[0]}: not a field of a {kind} case ({', '.join(FIELDS[kind])}) "
            f"nor a dotted {' / '.join(p + '...' for p in PREFIXES)} name"
        )
    bad = [m for m in metrics if m not in METRICS[kind]]
    if bad:
        raise ConfigError(
            f"{where}: metric {bad[0]!r}: a {kind} case gives {', '.join(METRICS[kind])}"
        )
    _setup({**FIELDS[kind], **case})  # the vehicle, controller and calibration build
    if kind == "scenario":
        _scenario_of({**FIELDS[kind], **case})


def _run_figures(modes: np.ndarray, faults: np.ndarray) -> dict[str, Any]:
    out = {f"ticks_{m.name.lower()}": int(np.count_nonzero(modes == m)) for m in Mode}
    out["fault_ticks"] = int(np.count_nonzero(faults != Fault.NONE))
    return out


def _setup(case: dict[str, Any]) -> tuple[VehicleParams, ControllerConfig, Calibration]:
    """The case's vehicle and controller, and the calibration the controller runs with: the
    case's ``calibration`` (a file), or "derived" (from this case's vehicle, its overrides
    applied: geometry, ratios, displacements; no fitted slip map), else the one the
    controller or vehicle file names (``closedloop.calibration_for``); a vehicle naming none
    is refused (a fit per case is not built: never Eq. 13 silently)."""
    vehicle, config = vehicle_of(case), controller_of(case)
    name = str(case.get("calibration") or "")
    if not (name or config.calibration or vehicle.calibration):
        raise ConfigError(
            f"vehicle {case['vehicle']!r} names no calibration: give the case a calibration "
            f'(a file, or "derived": from each case\'s vehicle, Eq. 13, no slip map)'
        )
    return vehicle, config, calibration_for(vehicle, config.calibration, name or None)


def turn_of(case: dict[str, Any]) -> TurnCase:
    """A ``steady-turn`` case as ``verify curvature``'s turn."""
    case = {**FIELDS["steady-turn"], **case}
    vehicle, config, cal = _setup(case)
    gear = str(case["gear"])
    if gear not in vehicle.forward_gears:
        raise ConfigError(f"gear {gear!r}: {vehicle.name} has {', '.join(vehicle.forward_gears)}")
    if (case["engine_rpm"] is None) == (case["speed_kmh"] is None):
        raise ConfigError("a steady turn needs engine_rpm or speed_kmh (one of them)")
    if (case["k_req_1_m"] is None) == (case["steering_deg"] is None):
        raise ConfigError("a steady turn needs k_req_1_m or steering_deg (one of them)")
    speed = (
        gear_speed(cal, gear, float(case["engine_rpm"]))
        if case["engine_rpm"] is not None
        else float(case["speed_kmh"]) / 3.6
    )
    alpha = (
        float(case["steering_deg"])
        if case["steering_deg"] is not None
        else config.law.inverse(float(case["k_req_1_m"]), speed)
    )
    return TurnCase(
        vehicle,
        config,
        cal,
        gear,
        alpha,
        speed,
        bool(case["gyro"]),
        float(case["duration_s"]),
        str(case["core"]),
    )


def turn_run(case: dict[str, Any]) -> ClosedLoopRun:
    """A ``steady-turn`` case's run with every channel (``sweep case`` draws it)."""
    turn = turn_of(case)
    initial = InitialState(speed_m_s=turn.speed_m_s, gear=turn.gear)
    controller = Controller(turn.config, turn.cal)
    return run_driven(turn.vehicle, controller, turn_timeline(turn), initial, gyro=turn.gyro)


def _steady_turn(case: dict[str, Any], check: Check) -> dict[str, Any]:
    turn = turn_of(case)
    law = turn.config.law
    r = steady_turn(turn, check)
    k_req = law.required_curvature(turn.alpha_deg, r.speed_m_s)
    return {
        "k_req_1_m": k_req,
        "k_cmd_1_m": k_req * r.correction,
        "k_actual_1_m": r.k_actual,
        "k_theoretical_1_m": r.k_theoretical,
        "k_rel_err": r.k_actual / k_req - 1.0 if k_req else math.nan,
        "speed_m_s": r.speed_m_s,
        "correction": r.correction,
        "steady": r.steady,
        "h_final": r.h_final,
        "lateral_accel_max_m_s2": r.lateral_accel_max_m_s2,
        "pressure_max_pa": r.pressure_max_pa,
        "fault_ticks": r.fault_ticks,
        **{f"ticks_{m}": n for m, n in r.mode_ticks.items()},
    }


def required_path_deviation(states: np.ndarray, k_req: np.ndarray, dt: float) -> float:
    """Max distance between the path driven and the path k_req asks for: the required heading
    integrated along the distance actually travelled, from the same start."""
    v = np.hypot(states[:-1, S.VX], states[:-1, S.VY]) * np.sign(states[:-1, S.VX])
    heading = states[0, S.THETA] + np.concatenate([[0.0], np.cumsum(k_req * v * dt)])
    x = states[0, S.X] + np.concatenate([[0.0], np.cumsum(v * np.cos(heading[:-1]) * dt)])
    y = states[0, S.Y] + np.concatenate([[0.0], np.cumsum(v * np.sin(heading[:-1]) * dt)])
    return float(np.hypot(states[:, S.X] - x, states[:, S.Y] - y).max())


def scenario_run(case: dict[str, Any]) -> ClosedLoopRun:
    """A ``scenario`` case's closed-loop run, as the sweep runs it (``sweep case`` draws it)."""
    case = {**FIELDS["scenario"], **case}
    vehicle, config, cal = _setup(case)
    scenario = _scenario_of(case)
    return run_scenario(vehicle, Controller(config, cal), scenario, gyro=bool(case["gyro"]))


def _scenario(case: dict[str, Any], check: Check) -> dict[str, Any]:
    vehicle, config, cal = _setup(case)
    scenario = _scenario_of(case)
    controller = batch_controller(config, cal, str(case["core"]))
    run = run_timeline(
        vehicle,
        controller,
        scenario.driver_timeline(vehicle),
        scenario.initial_state(vehicle),
        gyro=bool(case["gyro"]),
        check=check,
    )
    st, cmd = run.states, run.commands
    k_req = cmd[:, F.CURVATURE_REQ_1_M]
    eps_v = vehicle.smoothing.speed_m_s
    k_actual = actual_curvature(st[1:, S.VX], st[1:, S.VY], st[1:, S.WZ], eps_v)
    moving = np.abs(st[1:, S.VX]) > 1.0
    k_err = (k_actual - k_req)[moving]
    return {
        "yaw_rate_max_rad_s": float(np.abs(st[:, S.WZ]).max()),
        "speed_final_kmh": float(3.6 * math.hypot(st[-1, S.VX], st[-1, S.VY])),
        "path_deviation_max_m": required_path_deviation(st, k_req, CONTROL_TICK_S),
        "curvature_rms_err_1_m": float(np.sqrt(np.mean(k_err**2))) if k_err.size else 0.0,
        "h_abs_max": float(np.abs(cmd[:, F.PUMP_H]).max()),
        "lateral_accel_max_m_s2": float(np.abs(run.aux[:, A.AY]).max()),
        "pressure_max_pa": float(np.maximum(st[:, S.P_PR], st[:, S.P_RET]).max()),
        **_run_figures(cmd[:, F.MODE], cmd[:, F.FAULT]),
    }


def lap_run(case: dict[str, Any], check: Check = None) -> tuple[Course, LapResult]:
    """A ``lap`` case's course (at the case's speed) and lap (``sweep case`` draws it)."""
    case = {**FIELDS["lap"], **case}
    vehicle, config, cal = _setup(case)
    course = at_speed(load_course(case["course"]), vehicle, float(case["speed_kmh"]))
    driver = load_driver(case["driver"])
    lap = run_stint(
        vehicle,
        config,
        cal,
        config.law,
        course,
        1,
        driver,
        gyro=bool(case["gyro"]),
        seed=int(case["seed"]),
        check=check,
        core=str(case["core"]),
    )[0]
    return course, lap


def _lap(case: dict[str, Any], check: Check) -> dict[str, Any]:
    _, lap = lap_run(case, check)
    return {
        "finished": lap.finished,
        "clean": is_clean(lap),
        "lap_time_s": lap.lap_time_s,
        "total_s": lap.total_s,
        "cones_hit": lap.cones_hit,
        "gates_missed": lap.gates_missed,
        "off_course_s": lap.off_course_s,
        "penalty_s": lap.penalty_s,
        **dataclasses.asdict(lap.measures),
    }


_RUNNERS: dict[str, Callable[[dict[str, Any], Check], dict[str, Any]]] = {
    "steady-turn": _steady_turn,
    "scenario": _scenario,
    "lap": _lap,
}


def deadline(timeout_s: float | None) -> Check:
    """A check that stops a case past ``timeout_s`` of wall time (None: never)."""
    if timeout_s is None:
        return None
    end = time.monotonic() + timeout_s

    def check(t_s: float) -> None:
        if time.monotonic() > end:
            raise TimeoutError(
                f"timeout_s = {timeout_s:g}: stopped after {t_s:.1f} s of simulated time"
            )

    return check


def run_case(case: dict[str, Any], timeout_s: float | None = None) -> dict[str, Any]:
    """One case's metrics (all of its kind's; the sweep keeps those the spec names); past
    ``timeout_s`` of wall time the case stops with TimeoutError (recorded as failed)."""
    full = {**FIELDS[case["kind"]], **case}
    return _RUNNERS[case["kind"]](full, deadline(timeout_s))
