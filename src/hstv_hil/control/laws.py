"""Steering laws (alpha -> k_req, Eq. 12 and its variants) and the chain of Eqs. 13-16.

A law is chosen by name in the controller config:

- ``linear``: Eq. 12, k_req proportional to the angle beyond the dead zone.
- ``progressive``: car-like (Fig. 7): the steering ratio dalpha/dk falls with the angle, from
  ``centre_to_lock_ratio`` times its value at full lock near the centre.
- ``speed-limited``: ``linear`` with k_max lowered to a_y,max / v^2 so that a full turn of the
  wheel never asks for more than the configured lateral acceleration.
- ``hard-link``: today's mechanical link: h a fixed function of alpha, whatever the gear (the
  baseline the electronic laws are compared against). It defines no curvature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hstv_hil.config import ConfigError, spec
from hstv_hil.control.calibration import Calibration

LAW_NAMES = ("linear", "progressive", "speed-limited", "hard-link")
#: Parameters only one law reads (the others ignore them): a sweep refuses to vary one for
#: a law that would ignore it (identical cases under different inputs).
LAW_ONLY = {
    "centre_to_lock_ratio": "progressive",
    "lateral_accel_max_m_s2": "speed-limited",
    "hard_link_h_at_lock": "hard-link",
}


@dataclass(frozen=True)
class SteeringLaw:
    name: str = spec(default="linear", doc="one of " + ", ".join(LAW_NAMES))
    alpha_max_deg: float = spec("deg", gt=0, le=720, default=60.0)
    dead_zone_deg: float = spec("deg", ge=0, default=2.0)
    k_max_1_m: float = spec("1/m", gt=0, default=0.1, doc="required curvature at full lock")
    centre_to_lock_ratio: float = spec("", ge=1, le=10, default=2.0, doc="progressive")
    lateral_accel_max_m_s2: float = spec("m/s^2", gt=0, default=2.94, doc="speed-limited")
    hard_link_h_at_lock: float = spec("", gt=0, le=1, default=1.0, doc="hard-link")

    def __post_init__(self) -> None:
        if self.name not in LAW_NAMES:
            raise ConfigError(f"name = {self.name!r}: must be one of {', '.join(LAW_NAMES)}")
        if self.dead_zone_deg >= self.alpha_max_deg:
            raise ConfigError(
                f"dead_zone_deg = {self.dead_zone_deg}: must be < alpha_max_deg "
                f"({self.alpha_max_deg})"
            )

    @property
    def is_hard_link(self) -> bool:
        return self.name == "hard-link"

    def deflection(self, alpha_deg: float) -> float:
        """Signed fraction of the usable travel in [-1, 1]: 0 inside the dead zone (Eq. 12)."""
        beyond = abs(alpha_deg) - self.dead_zone_deg
        if beyond <= 0.0:
            return 0.0
        u = min(beyond / (self.alpha_max_deg - self.dead_zone_deg), 1.0)
        return math.copysign(u, alpha_deg)

    def is_turned(self, alpha_deg: float) -> bool:
        """The wheel is out of its neutral position (the FSM's condition)."""
        return abs(alpha_deg) > self.dead_zone_deg

    def required_curvature(self, alpha_deg: float, speed_m_s: float) -> float:
        """k_req in 1/m, positive = left; 0 for the hard link."""
        u = self.deflection(alpha_deg)
        if self.name == "linear":
            return u * self.k_max_1_m
        if self.name == "progressive":
            # k/k_max = a u + (1-a) u^3: slope a at the centre, 3 - 2a at full lock.
            a = 3.0 / (self.centre_to_lock_ratio + 2.0)
            return self.k_max_1_m * (a * u + (1.0 - a) * u * u * u)
        if self.name == "speed-limited":
            k_lim = self.lateral_accel_max_m_s2 / max(speed_m_s * speed_m_s, 1e-9)
            return u * min(self.k_max_1_m, k_lim)
        return 0.0

    def hard_link_pump(self, alpha_deg: float) -> float:
        return self.deflection(alpha_deg) * self.hard_link_h_at_lock

    def inverse(self, k_req: float, speed_m_s: float) -> float:
        """The steering angle (deg) at which this law asks for k_req (for test drives)."""
        if self.is_hard_link:
            raise ConfigError("the hard-link law defines no curvature to invert")
        lo, hi = 0.0, 1.0  # bisection on the monotonic deflection -> curvature map
        span = self.alpha_max_deg - self.dead_zone_deg
        target = abs(k_req)
        if target > self.required_curvature(self.alpha_max_deg, speed_m_s):
            raise ConfigError(f"k_req = {k_req:g} 1/m: beyond this law's reach at full lock")
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.required_curvature(self.dead_zone_deg + mid * span, speed_m_s) < target:
                lo = mid
            else:
                hi = mid
        return math.copysign(self.dead_zone_deg + 0.5 * (lo + hi) * span, k_req)


def speed_difference_required(
    k_req: float, wheel_left: float, wheel_right: float, cal: Calibration
) -> float:
    """Eq. 14 (with Eq. 13's L/B): w_dw2 - w_dw1 for curvature k_req at the present speed.

    Signed by the direction of travel: backwards, the same k_req needs the opposite difference
    (car convention: the curvature of the path travelled keeps the sign of the wheel)."""
    return k_req * 0.5 * (wheel_left + wheel_right) * cal.track_base_m


def pump_feedforward(k_req: float, gear: str, cal: Calibration) -> float:
    """Eqs. 15-16 without i_FD (docs/model.md): h for curvature k_req in this gear.

    Reverse has a negative i_GB, which flips h: the car convention again. Neutral has no
    kinematic link between engine and tracks, so it has no feed-forward (0)."""
    i_gb = cal.gear_ratios.get(gear, 0.0)  # a gear it does not know: faulted, no feed-forward
    if i_gb == 0.0:
        return 0.0
    eta = cal.pump_volumetric_efficiency * cal.motor_volumetric_efficiency
    q_p = (
        k_req
        * (1.0 + cal.planetary_k)
        * cal.pto_ratio
        * cal.add_ratio
        / (i_gb * eta)
        * cal.motor_displacement_cm3
        * cal.track_base_m
        / 2.0
    )
    return q_p / cal.pump_displacement_cm3
