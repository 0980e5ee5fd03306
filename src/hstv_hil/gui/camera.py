"""The driver's cameras, as numbers (no Qt): world points (x, y, z; z up) to pixels.

``ChaseCamera`` looks from behind and above the vehicle in perspective; ``TopDownCamera``
looks straight down, either with the vehicle pointing up the screen (heading-up) or north-up
with room ahead of the vehicle (follow). All follow the vehicle every frame (no re-centring
jumps); the cameras' heading lags the vehicle's by a first-order time constant so that a
turn swings the view instead of snapping it, and a pivot does not spin the picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def _lagged(yaw: float | None, heading: float, dt_s: float, lag_s: float) -> float:
    if yaw is None or lag_s <= 0:
        return heading
    step = math.remainder(heading - yaw, 2 * math.pi)
    return yaw + step * (1.0 - math.exp(-max(dt_s, 0.0) / lag_s))


@dataclass
class ChaseCamera:
    back_m: float = 16.0  # behind the vehicle's centre
    height_m: float = 6.0  # above the ground
    pitch_deg: float = 13.0  # down from the horizontal
    fov_deg: float = 62.0  # horizontal field of view
    lag_s: float = 0.35
    near_m: float = 1.0
    x: float = 0.0  # the camera's position and heading, as last followed
    y: float = 0.0
    yaw: float | None = None

    def follow(self, x: float, y: float, heading: float, dt_s: float) -> None:
        self.yaw = _lagged(self.yaw, heading, dt_s, self.lag_s)
        self.x = x - self.back_m * math.cos(self.yaw)
        self.y = y - self.back_m * math.sin(self.yaw)

    def _axes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        yaw = self.yaw or 0.0
        th = math.radians(self.pitch_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        forward = np.array([c * math.cos(th), s * math.cos(th), -math.sin(th)])
        right = np.array([s, -c, 0.0])
        up = np.array([c * math.sin(th), s * math.sin(th), math.cos(th)])
        return forward, right, up

    def position(self) -> FloatArray:
        return np.array([self.x, self.y, self.height_m])

    def focal_px(self, width_px: float) -> float:
        return 0.5 * width_px / math.tan(math.radians(self.fov_deg) / 2)

    def project(
        self, points: FloatArray, width_px: float, height_px: float
    ) -> tuple[FloatArray, BoolArray]:
        """Pixels (n, 2) of (n, 3) world points, and which lie in front of the near plane."""
        forward, right, up = self._axes()
        rel = points - self.position()
        depth = rel @ forward
        ok = depth > self.near_m
        d = np.where(ok, depth, 1.0)
        f = self.focal_px(width_px)
        px = np.column_stack(
            [0.5 * width_px + f * (rel @ right) / d, 0.5 * height_px - f * (rel @ up) / d]
        )
        return px, ok

    def horizon_px(self, width_px: float, height_px: float) -> float:
        """Where the ground meets the sky on the screen."""
        return 0.5 * height_px - self.focal_px(width_px) * math.tan(math.radians(self.pitch_deg))

    def faces_camera(self, normal: FloatArray, centre: FloatArray) -> bool:
        return float(normal @ (self.position() - centre)) > 0.0

    def distance_m(self, points: FloatArray) -> FloatArray:
        """How far each point is from the camera (drawing order: the farthest first)."""
        return np.hypot(points[:, 0] - self.x, points[:, 1] - self.y)


@dataclass
class TopDownCamera:
    """Straight down. Heading-up: the whole scene turned so that the vehicle points up, at
    ``ahead_fraction`` of the height from the bottom (the look-ahead room is in front).
    North-up (``north_up``, the follow camera): +y up, +x right, the view's centre
    ``lead_fraction`` of the height ahead of the vehicle along its (lagged) heading."""

    metres_per_height: float = 60.0  # the screen's height in metres
    north_up: bool = False
    ahead_fraction: float = 0.3
    lead_fraction: float = 0.2
    lag_s: float = 0.08  # heading-up: just enough to take the tick-to-tick jitter out
    x: float = 0.0
    y: float = 0.0
    yaw: float | None = None

    def follow(self, x: float, y: float, heading: float, dt_s: float) -> None:
        self.yaw = _lagged(self.yaw, heading, dt_s, self.lag_s)
        self.x, self.y = x, y

    def project(
        self, points: FloatArray, width_px: float, height_px: float
    ) -> tuple[FloatArray, BoolArray]:
        yaw = self.yaw or 0.0
        scale = height_px / self.metres_per_height
        if self.north_up:
            lead = self.lead_fraction * self.metres_per_height
            cx, cy = self.x + lead * math.cos(yaw), self.y + lead * math.sin(yaw)
            up, anchor = 0.5 * math.pi, 0.5 * height_px
        else:
            cx, cy, up, anchor = self.x, self.y, yaw, (1.0 - self.ahead_fraction) * height_px
        dx, dy = points[:, 0] - cx, points[:, 1] - cy
        along = dx * math.cos(up) + dy * math.sin(up)
        left = -dx * math.sin(up) + dy * math.cos(up)
        px = np.column_stack([0.5 * width_px - scale * left, anchor - scale * along])
        return px, np.ones(points.shape[0], dtype=bool)

    def zoom(self, steps: float) -> None:
        """Mouse wheel: each step in 15 % closer (out for negative steps), 15-600 m high."""
        self.metres_per_height = min(600.0, max(15.0, self.metres_per_height / 1.15**steps))

    def faces_camera(self, normal: FloatArray, centre: FloatArray) -> bool:
        return float(normal[2]) > 0.5  # from straight above only the tops show

    def distance_m(self, points: FloatArray) -> FloatArray:
        return -points[:, 2]  # the lowest first, so the tops are drawn over the rest


Camera = ChaseCamera | TopDownCamera
