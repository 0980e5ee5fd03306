"""Plant and controller in one process, lock-step at the 10 ms control tick (no CAN).

One tick: the plant's sensors + the driver's controls -> ``Measurements`` -> controller ->
``Command`` -> the plant integrates the tick with it (``plant_steps_per_tick`` steps). This is
the composition the real-time Session reuses; here it runs as fast as the CPU allows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import ActuatorCommand, DriverInput, InitialState, Plant, Trajectory
from hstv_hil.model.state import N_INPUT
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


def calibration_mismatches(vehicle: VehicleParams, cal: Calibration) -> list[str]:
    """Where the controller's calibration differs from the simulated vehicle by more than
    0.5 % (a warning for the user, not an error: mistuned ECUs are worth simulating)."""
    tr, hy, body = vehicle.transmission, vehicle.hydrostatics, vehicle.body
    pairs = {
        "track_gauge_m": (cal.track_gauge_m, body.track_gauge_m),
        "track_base_m": (cal.track_base_m, body.track_base_m),
        "drive_wheel_radius_m": (
            cal.drive_wheel_radius_m,
            vehicle.running_gear.drive_wheel_radius_m,
        ),
        "planetary_k": (cal.planetary_k, tr.planetary_k),
        "final_drive_ratio": (cal.final_drive_ratio, tr.final_drive_ratio),
        "reverse_ratio": (cal.reverse_ratio, tr.reverse_ratio),
        "pto_ratio": (cal.pto_ratio, hy.pto_ratio),
        "add_ratio": (cal.add_ratio, hy.add_ratio),
        "pump_displacement_cm3": (cal.pump_displacement_cm3, hy.pump_displacement_cm3),
        "motor_displacement_cm3": (cal.motor_displacement_cm3, hy.motor_displacement_cm3),
        "pump_volumetric_efficiency": (
            cal.pump_volumetric_efficiency,
            1.0 - hy.pump_volumetric_loss,
        ),
        "motor_volumetric_efficiency": (
            cal.motor_volumetric_efficiency,
            1.0 - hy.motor_volumetric_loss,
        ),
    }
    out = [
        f"{name}: calibration {c:g}, vehicle {v:g}"
        for name, (c, v) in pairs.items()
        if not math.isclose(c, v, rel_tol=5e-3)
    ]
    if len(cal.forward_ratios) != len(tr.forward_ratios) or not all(
        math.isclose(a, b, rel_tol=5e-3)
        for a, b in zip(cal.forward_ratios, tr.forward_ratios, strict=True)
    ):
        out.append(
            f"forward_ratios: calibration {list(cal.forward_ratios)}, "
            f"vehicle {list(tr.forward_ratios)}"
        )
    return out


class ClosedLoop:
    """A plant and a controller stepped together, one 10 ms tick at a time."""

    def __init__(
        self,
        vehicle: VehicleParams,
        controller: CommandSource,
        plant_dt_s: float = CONTROL_TICK_S,
        gyro: bool = True,
    ) -> None:
        n = round(CONTROL_TICK_S / plant_dt_s)
        if n < 1 or abs(n * plant_dt_s - CONTROL_TICK_S) > 1e-12:
            raise ConfigError(f"dt = {plant_dt_s}: must divide the 10 ms control tick")
        self.plant = Plant(vehicle, plant_dt_s)
        self.controller = controller
        self.steps_per_tick = n
        self.gyro = gyro
        self.t_s = 0.0
        self._ticks = 0

    def reset(self, initial: InitialState | None = None) -> None:
        self.plant.reset(initial)
        self.controller.reset()
        self.t_s = 0.0
        self._ticks = 0

    def tick(self, driver: DriverControls) -> tuple[Measurements, Command]:
        """Measure, let the controller decide, integrate one tick with its command."""
        m = measure(self.plant.sensors(), driver, self.gyro)
        command = self.controller.step(m, self.t_s)
        self.plant.set_inputs(
            actuate(command),
            DriverInput(accelerator=driver.accelerator, brake=driver.brake, gear=driver.gear),
        )
        for _ in range(self.steps_per_tick):
            self.plant.advance()
        self._ticks += 1
        self.t_s = self._ticks * CONTROL_TICK_S
        return m, command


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


def run_scenario(
    vehicle: VehicleParams,
    controller: CommandSource,
    scenario: Scenario,
    plant_dt_s: float = CONTROL_TICK_S,
    gyro: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> ClosedLoopRun:
    """Drive a steering-angle scenario with the controller in the loop, recording every step."""
    loop = ClosedLoop(vehicle, controller, plant_dt_s, gyro)
    loop.reset(scenario.initial_state())
    timeline = scenario.driver_timeline(vehicle)
    n_ticks = timeline.t_s.shape[0]
    plant = loop.plant
    states = np.zeros((n_ticks + 1, plant.state.shape[0]))
    aux = np.zeros((n_ticks + 1, plant.aux.shape[0]))
    inputs = np.zeros((n_ticks, N_INPUT))
    channels = {name: np.zeros(n_ticks) for name in CONTROLLER_CHANNELS}
    states[0], aux[0] = plant.state, plant.aux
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
        states[i + 1], aux[i + 1], inputs[i] = plant.state, plant.aux, plant.inputs
        if progress is not None:
            progress(i + 1, n_ticks)
    traj = Trajectory(  # sampled at the tick, whatever the plant's own step
        t_s=np.arange(n_ticks + 1) * CONTROL_TICK_S,
        states=states,
        aux=aux,
        inputs=inputs,
        half_gauge_m=0.5 * vehicle.body.track_gauge_m,
        eps_v=vehicle.smoothing.speed_m_s,
    )
    return ClosedLoopRun(trajectory=traj, channels=channels)
