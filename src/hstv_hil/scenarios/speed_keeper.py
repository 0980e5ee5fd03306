"""A scripted driver's right foot: holds a target speed with the accelerator.

Scenarios say "30 km/h", not "52 % pedal", so that a manoeuvre means the same on any vehicle:
a pedal position that holds 30 km/h on one vehicle holds 22 km/h on a heavier one. The keeper
feeds forward the governor set speed that turns the engine at the target speed in the engaged
gear and trims it with a PI loop on the speed error (the droop governor's load-dependent
offset). In neutral there is no drive: the pedal it gives then only sets the engine speed.
"""

from __future__ import annotations

from dataclasses import dataclass

from hstv_hil.model.params import RPM, VehicleParams

PROPORTIONAL_PER_M_S = 0.15  # pedal per m/s of speed error
INTEGRAL_PER_M = 0.15  # pedal per metre of accumulated error
INTEGRAL_LIMIT = 0.3


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass
class SpeedKeeper:
    vehicle: VehicleParams
    tick_s: float
    integral: float = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def feed(self, target_m_s: float, gear: str) -> float:
        """The feed-forward pedal: the governor set speed for the target in this gear."""
        en = self.vehicle.engine
        idle, top = en.idle_rpm * RPM, (en.rated_rpm + en.governor_droop_rpm) * RPM
        return (self.vehicle.engine_speed_at(target_m_s, gear) - idle) / (top - idle)

    def pedal(self, target_m_s: float, speed_m_s: float, gear: str) -> float:
        """Accelerator (0..1) for this tick; speeds signed (negative = backwards)."""
        feed = self.feed(target_m_s, gear)
        error = abs(target_m_s) - abs(speed_m_s)
        self.integral = _clip(
            self.integral + INTEGRAL_PER_M * error * self.tick_s, -INTEGRAL_LIMIT, INTEGRAL_LIMIT
        )
        return _clip(feed + PROPORTIONAL_PER_M_S * error + self.integral, 0.0, 1.0)
