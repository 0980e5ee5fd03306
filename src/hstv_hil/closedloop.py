"""Plant and controller in one process, lock-step at the 10 ms control tick (no CAN).

One tick: the plant's sensors + the driver's controls -> ``Measurements`` -> controller ->
``Command`` -> the plant integrates the tick with it (its own error-controlled sub-steps).
This is the composition the real-time Session reuses; here it runs as fast as the CPU allows.
A scripted driver's target speed is turned into the pedal by the speed keeper here, so that
open-loop, closed-loop and Session runs of a scenario hold the same speed. Also here, because
it needs both the vehicle and the controller's types: the calibration a vehicle runs with.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration, load_calibration
from hstv_hil.control.controller import Controller, ControllerConfig, load_controller_config
from hstv_hil.model import coupled
from hstv_hil.model.coupled import D
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import (
    CHECK_EVERY,
    REAL_TIME,
    ActuatorCommand,
    CoupledRun,
    DriverInput,
    InitialState,
    IntegratorSettings,
    Plant,
    Trajectory,
)
from hstv_hil.model.state import N_INPUT, N_STATS, S
from hstv_hil.scenarios.speed_keeper import (
    INTEGRAL_LIMIT,
    INTEGRAL_PER_M,
    PROPORTIONAL_PER_M_S,
    SpeedKeeper,
)
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, DriverTimeline, Scenario
from hstv_hil.signals import (
    ALL_SENSORS,
    SENSORS_WITHOUT_GYRO,
    Command,
    CommandSource,
    Measurements,
)

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class DriverControls:
    """What the test driver does in one tick."""

    steering_angle_deg: float = 0.0  # positive = left
    turn_in_place: bool = False
    accelerator: float = 0.0
    brake: float = 0.0
    gear: str = "N"
    target_speed_m_s: float = math.nan  # a scripted driver's speed keeper works the pedal
    starter: bool = False  # held: cranks the engine (the only way to restart it after a stall)


def check_controls(d: DriverControls, gears: set[str]) -> None:
    """Refuse controls a driver cannot give (ConfigError, in the caller's thread)."""
    if d.gear not in gears:
        raise ConfigError(f"gear {d.gear!r}: unknown; allowed: {', '.join(sorted(gears))}")
    for name in ("accelerator", "brake"):
        v = getattr(d, name)
        if not 0.0 <= v <= 1.0:
            raise ConfigError(f"{name} = {v}: must be in [0, 1]")
    if not (math.isfinite(d.steering_angle_deg) and abs(d.steering_angle_deg) <= 720.0):
        raise ConfigError(f"steering_angle_deg = {d.steering_angle_deg}: must be in [-720, 720]")


def driver_at(timeline: DriverTimeline, i: int) -> DriverControls:
    """The driver's controls of tick i of a scenario."""
    return DriverControls(
        steering_angle_deg=float(timeline.steering_deg[i]),
        turn_in_place=bool(timeline.turn_in_place[i]),
        accelerator=float(timeline.accelerator[i]),
        brake=float(timeline.brake[i]),
        gear=timeline.gear[i],
        target_speed_m_s=float(timeline.target_speed_m_s[i]),
    )


def measure(
    sensors: tuple[float, float, float, float], driver: DriverControls, gyro: bool
) -> Measurements:
    w_left, w_right, w_engine, yaw_rate = sensors
    return Measurements(
        steering_angle_deg=driver.steering_angle_deg,
        turn_in_place=driver.turn_in_place,
        gear=driver.gear,
        accelerator=driver.accelerator,
        wheel_left_rad_s=w_left,
        wheel_right_rad_s=w_right,
        engine_rad_s=w_engine,
        yaw_rate_rad_s=yaw_rate if gyro else 0.0,
        sensor_ok=ALL_SENSORS if gyro else SENSORS_WITHOUT_GYRO,
    )


def actuate(command: Command) -> ActuatorCommand:
    return ActuatorCommand(pump_h=command.pump_h, gearbox_brake=float(command.gearbox_brake))


def driver_input(d: DriverControls) -> DriverInput:
    """What of the driver's controls acts on the vehicle directly (not through the ECU)."""
    return DriverInput(accelerator=d.accelerator, brake=d.brake, gear=d.gear, starter=d.starter)


def calibration_from_vehicle(vehicle: VehicleParams, slip_correction: float = 1.0) -> Calibration:
    """The ECU's calibration as the vehicle file says (``hstv-hil calibrate`` adds the fitted
    slip correction)."""
    tr, hy, body = vehicle.transmission, vehicle.hydrostatics, vehicle.body
    return Calibration(
        track_gauge_m=body.track_gauge_m,
        track_base_m=body.track_base_m,
        drive_wheel_radius_m=vehicle.running_gear.drive_wheel_radius_m,
        planetary_k=tr.planetary_k,
        final_drive_ratio=tr.final_drive_ratio,
        forward_ratios=tr.forward_ratios,
        reverse_ratio=tr.reverse_ratio,
        pto_ratio=hy.pto_ratio,
        add_ratio=hy.add_ratio,
        pump_displacement_cm3=hy.pump_displacement_cm3,
        motor_displacement_cm3=hy.motor_displacement_cm3,
        pump_volumetric_efficiency=1.0 - hy.pump_volumetric_loss,
        motor_volumetric_efficiency=1.0 - hy.motor_volumetric_loss,
        slip_correction=slip_correction,
        vehicle=vehicle.name,
    )


def calibration_mismatches(vehicle: VehicleParams, cal: Calibration) -> list[str]:
    """Where the controller's calibration differs from the simulated vehicle by more than
    0.5 % (mistuned ECUs are worth simulating: a warning for runs, a refusal for verify)."""
    own = calibration_from_vehicle(vehicle)
    out = []
    for f in dataclasses.fields(Calibration):
        if f.name in ("slip_correction", "slip_map", "vehicle", "fit"):  # fitted, not in the file
            continue
        c, v = getattr(cal, f.name), getattr(own, f.name)
        if isinstance(c, tuple):
            same = len(c) == len(v) and all(
                math.isclose(a, b, rel_tol=5e-3) for a, b in zip(c, v, strict=True)
            )
            if not same:
                out.append(f"{f.name}: calibration {list(c)}, vehicle {list(v)}")
        elif not math.isclose(c, v, rel_tol=5e-3):
            out.append(f"{f.name}: calibration {c:g}, vehicle {v:g}")
    return out


#: A vehicle file's ``calibration = "derived"``: the ECU's calibration derived from the file
#: alone (Eq. 13, no slip map), on purpose (generated vehicles, studies of Eq. 13).
DERIVED = "derived"

#: What fits a calibration for a vehicle that names none and writes it to
#: ``fitted_calibration_path`` (the CLI sets it: ``verify.calibrate.fit_on_first_use``).
FIT_ON_FIRST_USE: Callable[[VehicleParams], None] | None = None
_said: set[str] = set()


def fitted_calibration_path(vehicle: VehicleParams) -> Path:
    """Where the calibration fitted for this vehicle on first use is cached: keyed by the
    vehicle's whole content (an edited file is a new key)."""
    body = json.dumps(dataclasses.asdict(vehicle), sort_keys=True, default=str)
    digest = hashlib.sha256(body.encode()).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "hstv-hil" / "calibrations" / f"{vehicle.name}-{digest}.toml"


def _say_once(line: str) -> None:
    if line not in _said:
        _said.add(line)
        print(f"hstv-hil: {line}", file=sys.stderr)


def calibration_for(
    vehicle: VehicleParams, config_calibration: str = "", override: str | None = None
) -> Calibration:
    """The calibration the ECU runs with: ``override`` (--calibration), else the controller
    config's if it names one, else the one the vehicle file names (``"derived"``: from the
    file alone). A vehicle that names none gets one fitted on first use (cached by its
    content, one line saying so); where nothing can fit it (no FIT_ON_FIRST_USE: an API
    call, a sweep's worker) the derived one, with a warning: never Eq. 13 silently."""
    name = override or config_calibration or vehicle.calibration
    if name == DERIVED:
        return calibration_from_vehicle(vehicle)
    if name:
        return load_calibration(name)
    path = fitted_calibration_path(vehicle)
    if not path.exists() and FIT_ON_FIRST_USE is not None:
        FIT_ON_FIRST_USE(vehicle)
    if path.exists():
        _say_once(f"{vehicle.name} names no calibration: the one fitted for it ({path})")
        return load_calibration(str(path))
    _say_once(
        f"warning: {vehicle.name} names no calibration: running on Eq. 13 alone, no slip map "
        f'(hstv-hil calibrate --vehicle FILE --fit-slip --out C.toml, or calibration = "derived")'
    )
    return calibration_from_vehicle(vehicle)


def controller_on(
    vehicle: VehicleParams,
    controller: str,
    calibration: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> tuple[ControllerConfig, Calibration]:
    """A controller config (fields overridden by dotted name) and the calibration it runs
    with on this vehicle (:func:`calibration_for`; ``calibration``: --calibration)."""
    config = load_controller_config(controller, overrides)
    return config, calibration_for(vehicle, config.calibration, calibration)


def mismatch_line(vehicle: VehicleParams, cal: Calibration) -> str | None:
    """One line naming what differs, or None when the calibration fits the vehicle."""
    diffs = calibration_mismatches(vehicle, cal)
    if not diffs:
        return None
    made_for = f" (made for {cal.vehicle})" if cal.vehicle else ""
    return (
        f"calibration{made_for} does not match vehicle {vehicle.name}: {'; '.join(diffs)} "
        f"(hstv-hil calibrate --vehicle {vehicle.name} --out C.toml writes one)"
    )


class ClosedLoop:
    """A plant and a controller stepped together, one 10 ms tick at a time."""

    def __init__(
        self,
        vehicle: VehicleParams,
        controller: CommandSource,
        integrator: IntegratorSettings = REAL_TIME,
        gyro: bool = True,
    ) -> None:
        self.plant = Plant(vehicle, CONTROL_TICK_S, integrator)
        self.controller = controller
        self.gyro = gyro
        self.keeper = SpeedKeeper(vehicle, CONTROL_TICK_S)
        self.applied = DriverControls()  # the last tick's controls, the keeper's pedal in
        self.t_s = 0.0
        self._ticks = 0

    def reset(self, initial: InitialState | None = None) -> None:
        self.plant.reset(initial)
        self.controller.reset()
        self.keeper.reset()
        self.t_s = 0.0
        self._ticks = 0

    def tick(self, driver: DriverControls) -> tuple[Measurements, Command]:
        """Measure, let the controller decide, integrate one tick with its command."""
        driver = with_kept_speed(driver, self.keeper, self.plant)
        m = measure(self.plant.sensors(), driver, self.gyro)
        command = self.controller.step(m, self.t_s)
        self.plant.set_inputs(actuate(command), driver_input(driver))
        self.plant.advance()
        self.applied = driver
        self._ticks += 1
        self.t_s = self._ticks * CONTROL_TICK_S
        return m, command


def with_kept_speed(driver: DriverControls, keeper: SpeedKeeper, plant: Plant) -> DriverControls:
    """The driver's controls with the speed keeper's pedal where a target speed is given."""
    if math.isnan(driver.target_speed_m_s):
        return driver
    pedal = keeper.pedal(driver.target_speed_m_s, float(plant.state[S.VX]), driver.gear)
    return dataclasses.replace(driver, accelerator=pedal)


#: Per-tick controller channels a closed-loop run records (name -> unit).
CONTROLLER_CHANNELS = {
    "steering_angle_deg": "deg",
    "turn_in_place": "",
    "mode": "",
    "fault": "",
    "pump_h_cmd": "",
    "gearbox_brake_cmd": "",
    "curvature_req_1_m": "1/m",
    "curvature_cmd_1_m": "1/m",
    "curvature_est_1_m": "1/m",
    "correction": "",
    "dw_req_rad_s": "rad/s",
    "dw_meas_rad_s": "rad/s",
}


@dataclass(frozen=True)
class ClosedLoopRun:
    trajectory: Trajectory  # plant states at every tick; inputs as the plant saw them
    channels: dict[str, FloatArray]  # CONTROLLER_CHANNELS, one value per tick


class _Recorder:
    """States, auxiliaries, applied inputs and integrator statistics of a run, per tick."""

    def __init__(self, plant: Plant, n_ticks: int) -> None:
        self.plant = plant
        self.states = np.zeros((n_ticks + 1, plant.state.shape[0]))
        self.aux = np.zeros((n_ticks + 1, plant.aux.shape[0]))
        self.inputs = np.zeros((n_ticks, N_INPUT))
        self.stats = np.zeros((n_ticks, N_STATS))
        self.states[0], self.aux[0] = plant.state, plant.aux

    def record(self, i: int) -> None:
        p = self.plant
        self.states[i + 1], self.aux[i + 1], self.inputs[i] = p.state, p.aux, p.inputs
        self.stats[i] = p.tick_stats

    def trajectory(self, vehicle: VehicleParams) -> Trajectory:
        n = self.inputs.shape[0]
        return Trajectory(  # sampled at the tick
            t_s=np.arange(n + 1, dtype=np.float64) * CONTROL_TICK_S,
            states=self.states,
            aux=self.aux,
            inputs=self.inputs,
            half_gauge_m=0.5 * vehicle.body.track_gauge_m,
            eps_v=vehicle.smoothing.speed_m_s,
            stats=self.stats,
        )


def run_scenario(
    vehicle: VehicleParams,
    controller: CommandSource,
    scenario: Scenario,
    integrator: IntegratorSettings = REAL_TIME,
    gyro: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> ClosedLoopRun:
    """Drive a steering-angle scenario with the controller in the loop, recording every tick."""
    timeline, initial = scenario.driver_timeline(vehicle), scenario.initial_state(vehicle)
    return run_driven(vehicle, controller, timeline, initial, integrator, gyro, progress)


def run_driven(
    vehicle: VehicleParams,
    controller: CommandSource,
    timeline: DriverTimeline,
    initial: InitialState,
    integrator: IntegratorSettings = REAL_TIME,
    gyro: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> ClosedLoopRun:
    """A driver's timeline with the controller in the loop, every tick and channel recorded."""
    loop = ClosedLoop(vehicle, controller, integrator, gyro)
    loop.reset(initial)
    n_ticks = timeline.t_s.shape[0]
    rec = _Recorder(loop.plant, n_ticks)
    channels = {name: np.zeros(n_ticks) for name in CONTROLLER_CHANNELS}
    for i in range(n_ticks):
        driver = driver_at(timeline, i)
        _, cmd = loop.tick(driver)
        d = getattr(controller, "diagnostics", None)  # only an in-process controller has them
        nan = math.nan
        row = (
            driver.steering_angle_deg,
            driver.turn_in_place,
            cmd.mode,
            cmd.fault,
            cmd.pump_h,
            cmd.gearbox_brake,
            cmd.curvature_req_1_m,
            d.curvature_cmd_1_m if d else nan,
            d.curvature_est_1_m if d else nan,
            d.correction if d else nan,
            d.dw_req_rad_s if d else nan,
            d.dw_meas_rad_s if d else nan,
        )
        for name, value in zip(CONTROLLER_CHANNELS, row, strict=True):
            channels[name][i] = value
        rec.record(i)
        if progress is not None:
            progress(i + 1, n_ticks)
    return ClosedLoopRun(trajectory=rec.trajectory(vehicle), channels=channels)


def run_open_loop(
    vehicle: VehicleParams,
    scenario: Scenario,
    integrator: IntegratorSettings = REAL_TIME,
) -> Trajectory:
    """A scripted-pump scenario tick by tick (its speed keeper needs the vehicle's speed);
    for a scenario without one this equals ``simulate(..., scenario.tick_inputs(vehicle))``."""
    if scenario.needs_controller:
        raise ConfigError(
            f"scenario {scenario.name!r} steers with steering_deg: it needs a controller"
        )
    plant = Plant(vehicle, CONTROL_TICK_S, integrator)
    plant.reset(scenario.initial_state(vehicle))
    keeper = SpeedKeeper(vehicle, CONTROL_TICK_S)
    timeline = scenario.driver_timeline(vehicle)
    pump_h, gb_brake = scenario.scripted_actuators()
    n_ticks = timeline.t_s.shape[0]
    rec = _Recorder(plant, n_ticks)
    for i in range(n_ticks):
        driver = with_kept_speed(driver_at(timeline, i), keeper, plant)
        plant.set_inputs(
            ActuatorCommand(pump_h=float(pump_h[i]), gearbox_brake=float(gb_brake[i])),
            driver_input(driver),
        )
        plant.advance()
        rec.record(i)
    return rec.trajectory(vehicle)


def run_any(
    vehicle: VehicleParams,
    scenario: Scenario,
    controller: CommandSource | None,
    integrator: IntegratorSettings = REAL_TIME,
    gyro: bool = True,
) -> Trajectory:
    """Open or closed loop, whichever the scenario needs (closed loop needs ``controller``)."""
    if scenario.needs_controller:
        if controller is None:
            raise ConfigError(f"scenario {scenario.name!r} needs a controller")
        return run_scenario(vehicle, controller, scenario, integrator, gyro).trajectory
    return run_open_loop(vehicle, scenario, integrator)


@runtime_checkable
class CompiledController(Protocol):
    """A controller a compiled loop can call (``firmware.sil.SilController``)."""

    def reset(self) -> None: ...
    def flat_entry(self) -> tuple[int, int]: ...  # the step function's and state's addresses
    def gear_code(self, gear: str) -> int: ...


def drive_table(
    vehicle: VehicleParams, timeline: DriverTimeline, gear_code: Callable[[str], int]
) -> FloatArray:
    """A timeline as ``model.coupled``'s drive table (the keeper's feed-forward per tick)."""
    n = timeline.t_s.shape[0]
    table = np.zeros((n, coupled.N_DRIVE))
    table[:, D.STEERING_DEG] = timeline.steering_deg
    table[:, D.TURN_IN_PLACE] = timeline.turn_in_place
    table[:, D.ACCELERATOR] = timeline.accelerator
    table[:, D.BRAKE] = timeline.brake
    table[:, D.TARGET_SPEED_M_S] = timeline.target_speed_m_s
    keeper = SpeedKeeper(vehicle, CONTROL_TICK_S)
    feeds: dict[tuple[float, str], float] = {}
    for g in set(timeline.gear):
        rows = np.fromiter((x == g for x in timeline.gear), dtype=bool, count=n)
        table[rows, D.GEAR_CODE] = gear_code(g)
        table[rows, D.GEAR_RATIO] = vehicle.gear_ratio(g)
        for i in np.flatnonzero(rows & ~np.isnan(timeline.target_speed_m_s)):
            key = (float(timeline.target_speed_m_s[i]), g)
            if key not in feeds:
                feeds[key] = keeper.feed(*key)
            table[i, D.KEEPER_FEED] = feeds[key]
    return table


def run_timeline(
    vehicle: VehicleParams,
    controller: CommandSource | CompiledController,
    timeline: DriverTimeline,
    initial: InitialState,
    integrator: IntegratorSettings = REAL_TIME,
    gyro: bool = True,
    check: Callable[[float], None] | None = None,
) -> CoupledRun:
    """A timeline driven with the controller in the loop: a compiled controller in one
    compiled loop (``model.coupled``, at about the plant's own cost per tick), any other
    tick by tick through ``ClosedLoop``: the same run, bit for bit (tests/test_coupled.py).
    The commands' columns are those of firmware/c/hstv_host.h. ``check(t)`` every
    ``CHECK_EVERY`` ticks may raise to stop the run (a sweep's timeout)."""
    if isinstance(controller, CompiledController):
        plant = Plant(vehicle, CONTROL_TICK_S, integrator)
        plant.reset(initial)
        controller.reset()
        keeper = np.array([PROPORTIONAL_PER_M_S, INTEGRAL_PER_M, INTEGRAL_LIMIT, 0.0])
        sensor_ok = ALL_SENSORS if gyro else SENSORS_WITHOUT_GYRO
        table = drive_table(vehicle, timeline, controller.gear_code)
        entry = controller.flat_entry()
        return plant.run_coupled(table, keeper, entry, gyro, int(sensor_ok), check)
    loop = ClosedLoop(vehicle, controller, integrator, gyro)
    loop.reset(initial)
    n = timeline.t_s.shape[0]
    rec = _Recorder(loop.plant, n)
    commands = np.full((n, coupled.N_OUT), math.nan)
    for i in range(n):
        _, c = loop.tick(driver_at(timeline, i))
        d = getattr(controller, "diagnostics", None)
        commands[i, :5] = (c.pump_h, c.gearbox_brake, c.mode, c.fault, c.curvature_req_1_m)
        if d is not None:
            commands[i, 5:] = (d.correction, d.dw_req_rad_s, d.dw_meas_rad_s)
        rec.record(i)
        if check is not None and (i + 1) % CHECK_EVERY == 0:
            check(loop.t_s)
    return CoupledRun(states=rec.states, aux=rec.aux, stats=rec.stats, commands=commands)


CORES = ("auto", "c", "python")


def batch_controller(
    config: ControllerConfig, cal: Calibration, core: str = "auto"
) -> CommandSource:
    """The controller for a batch run: "c" the C core (for ``run_timeline``'s compiled loop),
    "python" the Python controller, "auto" the C core where a C compiler builds it. The two
    give the same commands bit for bit (tests/firmware/test_back_to_back.py). "fmu:PATH.fmu
    [?map=MAP.toml]": an FMU (docs/fmu.md), whatever ``config`` says."""
    from hstv_hil.fmu.controller import FmuController, parse_link

    if (fmu := parse_link(core)) is not None:
        return FmuController(*fmu)
    if core not in CORES:
        raise ConfigError(f"core {core!r}: one of {', '.join(CORES)}, or fmu:PATH.fmu")
    if core != "python":
        from hstv_hil.firmware.sil import SilController

        try:
            return SilController(config, cal)
        except ConfigError:
            if core == "c":
                raise
    return Controller(config, cal)
