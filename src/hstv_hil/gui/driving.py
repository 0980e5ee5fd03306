"""Driving with the keyboard, and the gear changes a real gearbox would refuse (no Qt here).

Keys act on their own timestamps, not on the frames: the controls move at a fixed rate while
a key is held, integrated from the press to the release, so a 0.1 s tap turns the wheel
STEER_RATE_DEG_S x 0.1 s whatever the frame rate. Released, the wheel holds its angle; C sends
it back to the centre (at CENTRE_RATE_DEG_S, until it is there or Left / Right is pressed).
The wheel stops at the law's lock. Up / Down move the accelerator while held; B applies the
brake while held, proportionally to how long, and it comes off at BRAKE_RELEASE_PER_S when
B is released.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hstv_hil.model.params import RPM, VehicleParams

STEER_RATE_DEG_S = 60.0  # 1 s from the centre to a 60 deg lock
CENTRE_RATE_DEG_S = 120.0
ACCEL_RATE_PER_S = 0.5  # 0 -> 100 % in 2 s
BRAKE_RATE_PER_S = 1.0  # 0 -> 100 % in 1 s
BRAKE_RELEASE_PER_S = 4.0
REVERSE_ENGAGE_KMH = 3.0  # R (or a forward gear when rolling back) only below this

KEYS = ("left", "right", "centre", "accelerate", "decelerate", "brake")


def _towards(value: float, target: float, step: float) -> float:
    return target if abs(target - value) <= step else value + step * (1 if target > value else -1)


@dataclass
class KeyboardControls:
    """The wheel angle, accelerator and brake the keys hold, at any time ``t`` (s)."""

    lock_deg: float
    angle_deg: float = 0.0
    accelerator: float = 0.0
    brake: float = 0.0
    t: float = 0.0
    held: set[str] = field(default_factory=set)
    centring: bool = False
    steer_rate_deg_s: float = STEER_RATE_DEG_S
    centre_rate_deg_s: float = CENTRE_RATE_DEG_S

    def press(self, key: str, t: float) -> None:
        self.advance(t)
        self.held.add(key)
        if key == "centre":
            self.centring = True
        elif key in ("left", "right"):
            self.centring = False

    def release(self, key: str, t: float) -> None:
        self.advance(t)
        self.held.discard(key)

    def set_angle(self, angle_deg: float, t: float) -> None:
        """The mouse (or a script) sets the wheel: the keys go on from there."""
        self.advance(t)
        self.angle_deg = max(-self.lock_deg, min(self.lock_deg, angle_deg))
        self.centring = False

    def set_lock(self, lock_deg: float) -> None:
        self.lock_deg = lock_deg
        self.angle_deg = max(-lock_deg, min(lock_deg, self.angle_deg))

    def advance(self, t: float) -> None:
        """Move the controls from the last event to ``t``: rates are constant in between, so
        any split of that time into frames gives the same result."""
        dt = max(t - self.t, 0.0)
        self.t = max(t, self.t)
        if dt == 0.0:
            return
        left, right = "left" in self.held, "right" in self.held
        if left != right:
            target = self.lock_deg if left else -self.lock_deg
            self.angle_deg = _towards(self.angle_deg, target, self.steer_rate_deg_s * dt)
        elif self.centring:
            self.angle_deg = _towards(self.angle_deg, 0.0, self.centre_rate_deg_s * dt)
            self.centring = self.angle_deg != 0.0
        up, down = "accelerate" in self.held, "decelerate" in self.held
        if up != down:
            self.accelerator = _towards(self.accelerator, 1.0 if up else 0.0, ACCEL_RATE_PER_S * dt)
        if "brake" in self.held:
            self.brake = _towards(self.brake, 1.0, BRAKE_RATE_PER_S * dt)
        else:
            self.brake = _towards(self.brake, 0.0, BRAKE_RELEASE_PER_S * dt)


def top_speed_kmh(vehicle: VehicleParams, gear: str) -> float:
    """The speed at which a gear puts the engine at its rated speed (rolling, no slip)."""
    per_m_s = abs(vehicle.engine_speed_at(1.0, gear))  # engine rad/s per m/s: linear
    return 3.6 * vehicle.engine.rated_rpm * RPM / per_m_s if per_m_s else float("inf")


def gear_refusal(vehicle: VehicleParams, current: str, wanted: str, speed_kmh: float) -> str:
    """Why a gearbox would refuse this change now ('' if it takes it): into R while rolling
    forwards, into a forward gear while rolling back, or into a gear the speed would over-rev
    (a downshift, or a gear out of neutral, too fast)."""
    if wanted in (current, "N"):
        return ""
    if wanted == "R" and speed_kmh > REVERSE_ENGAGE_KMH:
        return f"R refused at {speed_kmh:.0f} km/h: stop first (below {REVERSE_ENGAGE_KMH:g} km/h)"
    if wanted != "R" and speed_kmh < -REVERSE_ENGAGE_KMH:
        return f"{wanted} refused rolling back at {-speed_kmh:.0f} km/h: stop first"
    top = top_speed_kmh(vehicle, wanted)
    if abs(speed_kmh) > top:
        return (
            f"{wanted} refused at {abs(speed_kmh):.0f} km/h: the engine would over-rev "
            f"(gear {wanted} tops out at {top:.0f} km/h)"
        )
    return ""
