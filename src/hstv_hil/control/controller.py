"""The curvilinear-motion controller: a 10 ms task, Measurements in, Command out (Fig. 6).

Per tick: detect sensor faults -> evaluate the FSM -> in ``straight`` / ``trn_default`` turn the
steering angle into k_req (the law), scale it by the calibration's slip map (if it has one) and
the curvature feedback's correction, into the required drive-wheel speed difference (Eqs.
13-14) and a feed-forward h for the gear (Eqs. 15-16), add a PI correction on the measured
speed difference; in ``trn_b2`` brake the gearbox and turn the steering deviation into a
yaw-rate demand; in ``trn_emergency`` make h proportional to the steering deviation. h is
rate limited and clipped to [-1, 1]; the PI integrator is protected against wind-up by
conditional integration and a bound.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hstv_hil.config import ConfigError, load, spec
from hstv_hil.control.calibration import Calibration, load_calibration
from hstv_hil.control.estimate import (
    CurvatureFeedback,
    actual_curvature,
    modelled_curvature,
    wheel_speed_estimate,
)
from hstv_hil.control.faults import FaultDetection, FaultMonitor
from hstv_hil.control.fsm import Conditions, next_mode
from hstv_hil.control.laws import SteeringLaw, pump_feedforward, speed_difference_required
from hstv_hil.signals import Command, Fault, Measurements, Mode, SensorOk

TASK_PERIOD_S = 0.01


@dataclass(frozen=True)
class SpeedDifferenceLoop:
    """PI on (w_dw2 - w_dw1), in loop-gain units: divided by d(dw)/dh at the engine speed."""

    proportional_gain: float = spec("", ge=0, default=0.3)
    integral_gain_1_s: float = spec("1/s", ge=0, default=6.0)
    integral_limit: float = spec("", gt=0, default=0.3, doc="bound of the integral, in h")
    h_rate_limit_per_s: float = spec("1/s", gt=0, default=3.0)
    min_engine_rad_s: float = spec("rad/s", gt=0, default=40.0, doc="gain-scheduling floor")


@dataclass(frozen=True)
class PivotTurn:
    speed_limit_m_s: float = spec("m/s", gt=0, default=0.5, doc="trn_b2 allowed below this")
    yaw_rate_max_rad_s: float = spec("rad/s", gt=0, default=0.5, doc="at full lock")


@dataclass(frozen=True)
class Emergency:
    h_at_lock: float = spec("", gt=0, le=1, default=0.3, doc="h = deflection * this")


@dataclass(frozen=True)
class AntiStall:
    """The engine's speed bounds the pump's authority: the HSSM's load must not stall it.
    Below ``stopped_below_rad_s`` the engine counts as stopped (a defined state, not a fault:
    h is taken to 0, the PI's integral cleared); from there to ``full_authority_rad_s`` the
    largest |h| rises linearly from 0 to 1 (an engine drooping under the HSSM's load is
    unloaded before it stalls)."""

    stopped_below_rad_s: float = spec("rad/s", gt=0, default=45.0, doc="~430 rpm")
    full_authority_rad_s: float = spec("rad/s", gt=0, default=70.0, doc="~670 rpm")

    def __post_init__(self) -> None:
        if self.full_authority_rad_s <= self.stopped_below_rad_s:
            raise ConfigError(
                f"anti_stall: full_authority_rad_s = {self.full_authority_rad_s:g} must be above "
                f"stopped_below_rad_s = {self.stopped_below_rad_s:g}"
            )

    def authority(self, engine_rad_s: float) -> float:
        """The largest |h| at this engine speed (1 where it is not a number: a missing
        signal is the fault monitor's to report)."""
        if not math.isfinite(engine_rad_s):
            return 1.0
        span = self.full_authority_rad_s - self.stopped_below_rad_s
        return min(max((engine_rad_s - self.stopped_below_rad_s) / span, 0.0), 1.0)


@dataclass(frozen=True)
class ControllerConfig:
    name: str = spec(default="")
    calibration: str = spec(
        default="",
        doc="configs/calibration/<name>.toml or path; empty: the one the vehicle file names",
    )
    law: SteeringLaw = spec(default=SteeringLaw())
    speed_loop: SpeedDifferenceLoop = spec(default=SpeedDifferenceLoop())
    pivot: PivotTurn = spec(default=PivotTurn())
    emergency: Emergency = spec(default=Emergency())
    faults: FaultDetection = spec(default=FaultDetection())
    feedback: CurvatureFeedback = spec(default=CurvatureFeedback())
    anti_stall: AntiStall = spec(default=AntiStall())

    def with_law(self, law: str | SteeringLaw) -> ControllerConfig:
        """The same controller with another steering law: by name (this law's parameters
        kept), or a whole law with its own parameters."""
        if isinstance(law, str):
            law = dataclasses.replace(self.law, name=law)
        return dataclasses.replace(self, law=law)


#: Where there is no vehicle to ask (a software ECU on its own): the default vehicle's.
DEFAULT_CALIBRATION = "hstv-18t"


def load_controller_config(
    name_or_path: str, overrides: Mapping[str, Any] | None = None
) -> ControllerConfig:
    """A shipped file by name or a path; ``overrides``: fields set by dotted name."""
    return load(ControllerConfig, "controller", name_or_path, overrides)


def load_controller(name_or_path: str) -> tuple[ControllerConfig, Calibration]:
    """The config and the calibration it names (else the default vehicle's); on a known
    vehicle use ``closedloop.controller_on`` instead, which asks the vehicle."""
    config = load_controller_config(name_or_path)
    return config, load_calibration(config.calibration or DEFAULT_CALIBRATION)


@dataclass(frozen=True, slots=True)
class Diagnostics:
    """Internal signals of the last tick (recording, plots, the GUI)."""

    speed_m_s: float = 0.0
    curvature_req_1_m: float = 0.0
    curvature_cmd_1_m: float = 0.0  # after the slip map's and the feedback's correction
    curvature_est_1_m: float = 0.0  # gyro-based, else the slip model's
    correction: float = 1.0  # k_cmd / k_req
    dw_req_rad_s: float = 0.0
    dw_meas_rad_s: float = 0.0
    h_feedforward: float = 0.0
    h_feedback: float = 0.0


@dataclass(frozen=True, slots=True)
class _Demand:
    """What one mode asks of the pump this tick."""

    h_ff: float
    dw_req: float = 0.0
    k_req: float = 0.0
    factor: float | None = None  # k_cmd / k_req: the slip map's x the outer loop's correction
    closed: bool = False  # whether the speed-difference PI acts


@dataclass
class _LoopState:
    mode: Mode = Mode.STRAIGHT
    fault: Fault = Fault.NONE  # latched while in trn_emergency
    h: float = 0.0
    integral_rad_s: float = 0.0
    correction: float = 1.0  # curvature feedback: k_cmd = correction * k_req
    pivot_correction: float = 1.0  # the same on the pivot's yaw-rate demand
    last: Diagnostics = field(default_factory=Diagnostics)


class Controller:
    def __init__(self, config: ControllerConfig, calibration: Calibration) -> None:
        self.config = config
        self.cal = calibration
        self._monitor = FaultMonitor(config.faults, calibration, TASK_PERIOD_S)
        self.reset()

    def reset(self) -> None:
        self._monitor.reset()
        fb = self.config.feedback
        # with a slip map the outer loop learns only what the map leaves (it starts at 1)
        constant = fb.enabled and not self.cal.slip_map
        correction = fb.initial(self.cal.slip_correction) if constant else 1.0
        self._s = _LoopState(correction=correction)

    @property
    def mode(self) -> Mode:
        return self._s.mode

    @property
    def diagnostics(self) -> Diagnostics:
        return self._s.last

    def step(self, m: Measurements, t: float) -> Command:
        s, law = self._s, self.config.law
        fault = self._monitor.check(m, t)
        speed = wheel_speed_estimate(m, self.cal)
        mode = self._next_mode(m, t, fault, speed)
        k_est = actual_curvature(m, self.cal, self.config.feedback)
        dw_meas = m.wheel_right_rad_s - m.wheel_left_rad_s
        authority = self.config.anti_stall.authority(m.engine_rad_s)
        if mode is Mode.TRN_EMERGENCY:
            h_at_lock = self.config.emergency.h_at_lock
            demand = _Demand(h_ff=law.deflection(m.steering_angle_deg) * h_at_lock)
        elif authority == 0.0:  # the engine stopped: the pump has nothing to turn it with
            demand = _Demand(h_ff=0.0)
        elif mode is Mode.TRN_B2:
            demand = self._pivot(m, dw_meas)
        elif law.is_hard_link:
            demand = _Demand(h_ff=law.hard_link_pump(m.steering_angle_deg))
        else:
            demand = self._curvature(m, speed, k_est, dw_meas)

        if demand.closed:
            h_fb = self._pi(demand.dw_req - dw_meas, demand.h_ff, m.engine_rad_s, authority)
        else:
            h_fb, s.integral_rad_s = 0.0, 0.0
            self._limit(demand.h_ff, authority)
        factor = s.correction if demand.factor is None else demand.factor
        s.last = Diagnostics(
            speed_m_s=speed,
            curvature_req_1_m=demand.k_req,
            curvature_cmd_1_m=demand.k_req * factor,
            curvature_est_1_m=self._estimate_for_display(m, speed, k_est, factor),
            correction=factor,
            dw_req_rad_s=demand.dw_req,
            dw_meas_rad_s=dw_meas,
            h_feedforward=demand.h_ff,
            h_feedback=h_fb,
        )
        return Command(
            pump_h=s.h,
            gearbox_brake=mode is Mode.TRN_B2,
            mode=mode,
            fault=s.fault,
            curvature_req_1_m=demand.k_req,
        )

    def _next_mode(self, m: Measurements, t: float, fault: Fault, speed: float) -> Mode:
        cfg, s = self.config, self._s
        conditions = Conditions(
            wheel_turned=cfg.law.is_turned(m.steering_angle_deg),
            pivot_allowed=(
                m.turn_in_place and m.gear == "N" and abs(speed) < cfg.pivot.speed_limit_m_s
            ),
            sensor_fault=fault is not Fault.NONE,
            sensors_recovered=self._monitor.recovered(t),
        )
        mode = next_mode(s.mode, conditions)
        if mode is not Mode.TRN_EMERGENCY:
            s.fault = Fault.NONE
        elif s.mode is not Mode.TRN_EMERGENCY:
            s.fault = fault  # latched: the cause stays visible while in the mode
        s.mode = mode
        return mode

    def _pivot(self, m: Measurements, dw_meas: float) -> _Demand:
        """trn_b2: the deflection sets a yaw-rate demand. Eq. 13's slip factor L/B applied to
        the pivot's own kinematics (theoretical yaw rate r dw / B) gives dw = w_z L / r."""
        cfg, s, cal = self.config, self._s, self.cal
        yaw_req = cfg.law.deflection(m.steering_angle_deg) * cfg.pivot.yaw_rate_max_rad_s
        dw_req = yaw_req * s.pivot_correction * cal.track_base_m / cal.drive_wheel_radius_m
        if cfg.feedback.enabled and m.sensor_ok & SensorOk.GYRO and self._tracks(dw_req, dw_meas):
            s.pivot_correction = self._adapted(s.pivot_correction, yaw_req, m.yaw_rate_rad_s)
        return _Demand(dw_req=dw_req, h_ff=dw_req / self._gain(m.engine_rad_s), closed=True)

    def _curvature(
        self, m: Measurements, speed: float, k_est: float | None, dw_meas: float
    ) -> _Demand:
        """straight / trn_default: Eqs. 12-16, the slip map's and the curvature feedback's
        correction applied."""
        cfg, s = self.config, self._s
        k_req = cfg.law.required_curvature(m.steering_angle_deg, abs(speed))
        factor = self.cal.slip_factor(m.gear, speed, k_req) * s.correction
        k_cmd = k_req * factor
        dw_req = speed_difference_required(k_cmd, m.wheel_left_rad_s, m.wheel_right_rad_s, self.cal)
        if m.gear == "N":  # no gear: the feed-forward from the engine-driven pump alone
            h_ff = dw_req / self._gain(m.engine_rad_s)
        else:
            h_ff = pump_feedforward(k_cmd, m.gear, self.cal)
        fb = cfg.feedback
        if (
            fb.enabled
            and k_est is not None
            and abs(k_req) >= fb.min_curvature_1_m
            and self._tracks(dw_req, dw_meas)
        ):
            s.correction = self._adapted(s.correction, k_req, k_est)
        return _Demand(k_req=k_req, factor=factor, dw_req=dw_req, h_ff=h_ff, closed=True)

    def _tracks(self, dw_req: float, dw_meas: float) -> bool:
        """The inner loop follows its demand: only then does the outer loop learn (while the
        tracks are still catching up, the curvature error says nothing about the slip)."""
        tol = self.config.feedback.adapt_tracking_tolerance
        return abs(dw_req - dw_meas) <= tol * abs(dw_req)

    def _estimate_for_display(
        self, m: Measurements, speed: float, k_est: float | None, factor: float
    ) -> float:
        if k_est is not None:
            return k_est
        if abs(speed) < self.config.feedback.min_speed_m_s:
            return 0.0
        return modelled_curvature(m, self.cal, factor)

    def _gain(self, engine_rad_s: float) -> float:
        # the floor first: max() keeps it when the engine speed is not a number (a missing
        # signal before the fault is debounced)
        w = max(self.config.speed_loop.min_engine_rad_s, engine_rad_s)
        return self.cal.speed_difference_per_h(w)

    def _limit(self, h_target: float, authority: float) -> float:
        """Rate-limit h and clip it to the engine's authority (AntiStall: a cut below the
        rate limit is immediate); returns the h sent. A target that is not a number (a
        missing signal before its fault is debounced) holds h where it is."""
        step = self.config.speed_loop.h_rate_limit_per_s * TASK_PERIOD_S
        s = self._s
        if math.isfinite(h_target):  # the rate limit, then the authority: both ways alike
            rate_limited = min(max(h_target, s.h - step), s.h + step)
            s.h = min(max(rate_limited, -authority), authority)
        return s.h

    def _pi(self, error_rad_s: float, h_ff: float, engine_rad_s: float, authority: float) -> float:
        """PI with conditional integration: the integral stops while h is held by the clip or
        the rate limit and the error pushes further the same way, and it is bounded, so it
        never winds up (a back-calculation through the rate limiter would instead make the
        integral follow the slowly moving h and hold it there)."""
        p, s = self.config.speed_loop, self._s
        gain = self._gain(engine_rad_s)
        h_wanted = h_ff + (p.proportional_gain * error_rad_s + s.integral_rad_s) / gain
        step = p.h_rate_limit_per_s * TASK_PERIOD_S
        upper, lower = min(authority, s.h + step), max(-authority, s.h - step)
        pushing_out = (h_wanted > upper and error_rad_s > 0.0) or (
            h_wanted < lower and error_rad_s < 0.0
        )
        if not pushing_out and math.isfinite(error_rad_s):  # NaN must not enter the integral
            limit = p.integral_limit * gain
            i = s.integral_rad_s + TASK_PERIOD_S * p.integral_gain_1_s * error_rad_s
            s.integral_rad_s = min(max(i, -limit), limit)
        h_fb = (p.proportional_gain * error_rad_s + s.integral_rad_s) / gain
        self._limit(h_ff + h_fb, authority)
        return h_fb

    def _adapted(self, correction: float, target: float, estimate: float) -> float:
        """The correction after integrating one tick of the relative error (multiplicative, so
        it carries over from a left turn to a right one)."""
        fb = self.config.feedback
        if target == 0.0:
            return correction
        rel_err = min(max((target - estimate) / target, -1.0), 1.0)
        c = correction + fb.integral_gain_1_s * rel_err * TASK_PERIOD_S
        return min(max(c, fb.correction_min), fb.correction_max)
