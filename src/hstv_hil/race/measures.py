"""Objective handling measures of one lap (the driver's workload and the vehicle's response).

- path deviation: the centre's distance from the lane centre, RMS and maximum;
- steering reversal rate: reversals of the steering-wheel angle larger than a gap
  (``REVERSAL_GAP_DEG``), per minute: the gap method of Markkula & Engstrom (2006), where a
  reversal is counted when the angle has moved back by at least the gap from its last
  extreme; a measure of how often the driver has to correct;
- RMS steering rate, deg/s (by finite differences between ticks);
- peak lateral acceleration, m/s^2, and the mean speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
REVERSAL_GAP_DEG = 1.0


@dataclass(frozen=True)
class HandlingMeasures:
    path_deviation_rms_m: float
    path_deviation_max_m: float
    steering_reversals_per_min: float
    steering_rate_rms_deg_s: float
    lateral_accel_peak_m_s2: float
    mean_speed_kmh: float


def steering_reversals(angle_deg: FloatArray, gap_deg: float = REVERSAL_GAP_DEG) -> int:
    """Reversals of at least ``gap_deg`` (the gap method)."""
    if angle_deg.shape[0] < 2:
        return 0
    count, direction = 0, 0  # +1 rising, -1 falling, 0 until it first moves by the gap
    extreme = float(angle_deg[0])
    for a in angle_deg[1:].tolist():
        if direction == 0:
            if abs(a - extreme) >= gap_deg:
                direction, extreme = (1 if a > extreme else -1), a
        elif (a - extreme) * direction > 0:
            extreme = a  # still going the same way
        elif abs(a - extreme) >= gap_deg:
            count, direction, extreme = count + 1, -direction, a
    return count


def handling_measures(
    t_s: FloatArray,
    lateral_m: FloatArray,
    steering_deg: FloatArray,
    lateral_accel_m_s2: FloatArray,
    speed_m_s: FloatArray,
) -> HandlingMeasures:
    if t_s.shape[0] < 2:
        return HandlingMeasures(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    duration_min = (t_s[-1] - t_s[0]) / 60.0
    rate = np.diff(steering_deg) / np.diff(t_s)
    return HandlingMeasures(
        path_deviation_rms_m=float(np.sqrt(np.mean(lateral_m**2))),
        path_deviation_max_m=float(np.max(np.abs(lateral_m))),
        steering_reversals_per_min=float(steering_reversals(steering_deg) / duration_min),
        steering_rate_rms_deg_s=float(np.sqrt(np.mean(rate**2))),
        lateral_accel_peak_m_s2=float(np.max(np.abs(lateral_accel_m_s2))),
        mean_speed_kmh=float(np.mean(speed_m_s)) * 3.6,
    )
