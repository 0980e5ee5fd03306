"""Sensor-fault detection: the trigger of trn_emergency.

Checked every tick, in this order (the first fault found is reported):

1. missing: the source marks the signal invalid (``SensorOk``) or it is not a finite number;
2. out of range: beyond the configured physical limit;
3. stuck: the value has not changed at all for ``stuck_time_s`` while the other drive wheel
   has moved by more than ``stuck_other_change_rad_s`` (a quantised signal of a steady vehicle
   is legitimately constant, so constancy alone proves nothing);
4. implausible: the two sides differ by more than the HSSM can make at this engine speed
   (Eq. 3 at full displacement, plus margins), for longer than the debounce time.

A fault must persist for ``debounce_ticks`` (missing, out of range) before it is reported;
recovery is reported after ``recovery_time_s`` without any fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hstv_hil.config import spec
from hstv_hil.control.calibration import Calibration
from hstv_hil.signals import Fault, Measurements, SensorOk


@dataclass(frozen=True)
class FaultDetection:
    wheel_speed_max_rad_s: float = spec("rad/s", gt=0, default=120.0, doc="~130 km/h")
    engine_speed_max_rad_s: float = spec("rad/s", gt=0, default=400.0, doc="~3800 rpm")
    engine_speed_min_rad_s: float = spec(
        "rad/s", le=0, default=-2.0, doc="a stopped crank rocks back this far on compression"
    )
    debounce_ticks: int = spec("ticks", ge=1, default=3)
    stuck_time_s: float = spec("s", gt=0, default=0.3)
    stuck_other_change_rad_s: float = spec("rad/s", gt=0, default=2.0)
    implausible_margin: float = spec("", ge=0, default=0.3, doc="relative, on the HSSM limit")
    implausible_offset_rad_s: float = spec("rad/s", ge=0, default=1.0)
    implausible_time_s: float = spec("s", gt=0, default=0.1)
    recovery_time_s: float = spec("s", ge=0, default=1.0)


class _Stuck:
    """Tracks how long one signal has kept exactly its value while the other side moved."""

    def __init__(self) -> None:
        self.value = math.nan
        self.since_s = 0.0
        self.other_at_change = 0.0

    def update(self, value: float, other: float, t: float, p: FaultDetection) -> bool:
        if value != self.value:
            self.value, self.since_s, self.other_at_change = value, t, other
            return False
        moved = abs(other - self.other_at_change) > p.stuck_other_change_rad_s
        return moved and t - self.since_s >= p.stuck_time_s


class FaultMonitor:
    def __init__(self, params: FaultDetection, calibration: Calibration, tick_s: float) -> None:
        self.p = params
        self.cal = calibration
        self.tick_s = tick_s
        self.reset()

    def reset(self) -> None:
        self._pending = Fault.NONE
        self._pending_ticks = 0
        self._stuck = (_Stuck(), _Stuck())
        self._implausible_since: float | None = None
        self._last_fault_s = -math.inf

    def _instant_fault(self, m: Measurements) -> Fault:
        p = self.p
        sides = (
            (m.wheel_left_rad_s, SensorOk.WHEEL_LEFT, Fault.WHEEL_LEFT_MISSING),
            (m.wheel_right_rad_s, SensorOk.WHEEL_RIGHT, Fault.WHEEL_RIGHT_MISSING),
        )
        for value, bit, missing in sides:
            if not (m.sensor_ok & bit) or not math.isfinite(value):
                return missing
        if not (m.sensor_ok & SensorOk.ENGINE) or not math.isfinite(m.engine_rad_s):
            return Fault.ENGINE_MISSING
        if abs(m.wheel_left_rad_s) > p.wheel_speed_max_rad_s:
            return Fault.WHEEL_LEFT_OUT_OF_RANGE
        if abs(m.wheel_right_rad_s) > p.wheel_speed_max_rad_s:
            return Fault.WHEEL_RIGHT_OUT_OF_RANGE
        if not (p.engine_speed_min_rad_s <= m.engine_rad_s <= p.engine_speed_max_rad_s):
            return Fault.ENGINE_OUT_OF_RANGE
        if m.gear not in self.cal.gear_ratios:
            return Fault.GEAR_UNKNOWN
        return Fault.NONE

    def _debounced(self, fault: Fault) -> Fault:
        if fault is Fault.NONE or fault is not self._pending:
            self._pending, self._pending_ticks = fault, 0
        if fault is not Fault.NONE:  # saturating, as the C core's int must
            self._pending_ticks = min(self._pending_ticks + 1, self.p.debounce_ticks)
        return fault if self._pending_ticks >= self.p.debounce_ticks else Fault.NONE

    def _kinematic_fault(self, m: Measurements, t: float) -> Fault:
        p = self.p
        left, right = m.wheel_left_rad_s, m.wheel_right_rad_s
        stuck_l = self._stuck[0].update(left, right, t, p)
        stuck_r = self._stuck[1].update(right, left, t, p)
        if stuck_l:
            return Fault.WHEEL_LEFT_STUCK
        if stuck_r:
            return Fault.WHEEL_RIGHT_STUCK
        limit = self.cal.speed_difference_per_h(m.engine_rad_s) / (
            self.cal.pump_volumetric_efficiency * self.cal.motor_volumetric_efficiency
        )
        if abs(right - left) > limit * (1.0 + p.implausible_margin) + p.implausible_offset_rad_s:
            if self._implausible_since is None:
                self._implausible_since = t
            if t - self._implausible_since >= p.implausible_time_s - 1e-9:
                return Fault.WHEEL_SPEEDS_IMPLAUSIBLE
        else:
            self._implausible_since = None
        return Fault.NONE

    def check(self, m: Measurements, t: float) -> Fault:
        """The fault detected at time t (NONE if the sensors look healthy)."""
        fault = self._debounced(self._instant_fault(m))
        if fault is Fault.NONE and self._pending is Fault.NONE:
            fault = self._kinematic_fault(m, t)
        if fault is not Fault.NONE:
            self._last_fault_s = t
        return fault

    def recovered(self, t: float) -> bool:
        return t - self._last_fault_s >= self.p.recovery_time_s
