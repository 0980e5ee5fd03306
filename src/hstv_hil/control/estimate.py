"""Actual-curvature estimate (the paper asks for "information to estimate the actual curvature").

With a yaw-rate gyro (``SensorOk.GYRO``): k = yaw rate / v, v = r (w1 + w2) / 2 from the
drive-wheel speeds (the tracks' mean longitudinal slip is small: the speed estimate is within
0.3 % of the true speed in the steady turns of ``hstv-hil verify curvature``).

Without a gyro the actual curvature is not observable, only modelled: the paper's relation
k_f ~ (B/L) k_t (Eq. 13), scaled by the calibration's fitted ``slip_correction`` (1 = the
paper). The outer loop then does not adapt; it applies that factor as a feed-forward, and holds
whatever it learnt while a gyro was valid if the gyro drops out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hstv_hil.config import spec
from hstv_hil.control.calibration import Calibration
from hstv_hil.signals import Measurements, SensorOk


@dataclass(frozen=True)
class CurvatureFeedback:
    enabled: bool = spec(default=False, doc="outer loop on the estimated actual curvature")
    integral_gain_1_s: float = spec("1/s", ge=0, default=1.5, doc="on the relative error")
    min_speed_m_s: float = spec("m/s", gt=0, default=1.0, doc="no adaptation below this")
    min_curvature_1_m: float = spec("1/m", gt=0, default=0.002, doc="no adaptation below this")
    adapt_tracking_tolerance: float = spec(
        "", gt=0, default=0.1, doc="adapt only while |dw_req - dw| <= this x |dw_req|"
    )
    correction_min: float = spec("", gt=0, le=1, default=0.5)
    correction_max: float = spec("", ge=1, default=2.0)

    def initial(self, slip_correction: float) -> float:
        """The loop's starting correction: the calibration's slip model, within its bounds."""
        return min(max(slip_correction, self.correction_min), self.correction_max)


def wheel_speed_estimate(m: Measurements, cal: Calibration) -> float:
    """Signed speed of the vehicle from the mean drive-wheel speed (m/s)."""
    return 0.5 * (m.wheel_left_rad_s + m.wheel_right_rad_s) * cal.drive_wheel_radius_m


def theoretical_curvature(m: Measurements, cal: Calibration) -> float:
    """Eq. 1 on the measured drive-wheel speeds (1/m; 0 when the tracks are at rest)."""
    s = m.wheel_right_rad_s + m.wheel_left_rad_s
    if abs(s) < 1e-6:
        return 0.0
    return (m.wheel_right_rad_s - m.wheel_left_rad_s) / s * 2.0 / cal.track_gauge_m


def actual_curvature(m: Measurements, cal: Calibration, fb: CurvatureFeedback) -> float | None:
    """Estimated curvature of the path travelled (1/m, positive = left in the direction of
    travel), or None where it is not observable (no gyro, or too slow)."""
    v = wheel_speed_estimate(m, cal)
    if not (m.sensor_ok & SensorOk.GYRO) or abs(v) < fb.min_speed_m_s:
        return None
    if not math.isfinite(m.yaw_rate_rad_s):
        return None
    return m.yaw_rate_rad_s / v


def modelled_curvature(m: Measurements, cal: Calibration, slip_factor: float) -> float:
    """The slip model without a gyro: k_f ~ (B/L) k_t / slip_factor."""
    return theoretical_curvature(m, cal) / (cal.slip_ratio * slip_factor)
