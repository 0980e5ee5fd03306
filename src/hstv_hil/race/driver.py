"""The automatic driver: pure pursuit on the lane centre, with a human's reaction delay and
steering-rate limit, and a speed keeper that slows for bends.

Steering: the point ``lookahead`` metres ahead on the lane centre (``max(lookahead_min_m,
lookahead_s * v)``) defines the arc through it, k = 2 sin(eta) / l_d (eta: its bearing from
the heading). The driver turns the wheel by ``steering_ratio_deg_m * k``, the same for every
law: it does not know which law it drives (a blind driver), so a law whose curvature per
degree differs from that ratio is felt, as a human would feel it, as the vehicle turning
more or less than expected; pure pursuit's position feedback corrects it. The command
reaches the wheel ``reaction_delay_s`` later, and the wheel turns at most
``steering_rate_deg_s``.

Speed: the target is the course's speed, lowered to sqrt(a_y / |k|) for the sharpest bend
within ``preview_s`` ahead; a PI on the speed error sets the accelerator, the brake acts
when the vehicle is more than 0.5 m/s too fast.

Learning: a driver learns how much the vehicle turns for a turn of the wheel. With
``adapt_time_constant_s`` > 0 the ratio is the wheel angle over the curvature the vehicle
is seen to make (yaw rate / speed), low-pass filtered with that time constant (starting
from ``steering_ratio_deg_m``); without it the fixed ratio favours the law whose ratio it
happens to equal (the linear law's, at the defaults).

Imprecision: a human never steers the same lap twice. The wheel gets a random
(Ornstein-Uhlenbeck) error of ``steering_noise_deg`` standard deviation and
``noise_time_constant_s``, seeded per lap, so repeated laps differ as a driver's would and a
comparison across laps has a spread to weigh differences against. With 0 every lap of a
law repeats exactly, and a ranking can only say the laws differed on one lap.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from hstv_hil.closedloop import DriverControls
from hstv_hil.config import build, read_toml, resolve, spec
from hstv_hil.scenarios.course import SAMPLE_M, Course
from hstv_hil.scenarios.timetable import CONTROL_TICK_S


@dataclass(frozen=True)
class AutoDriverConfig:
    name: str = spec(default="auto")
    lookahead_s: float = spec("s", gt=0, default=1.0, doc="look-ahead distance / speed")
    lookahead_min_m: float = spec("m", gt=0, default=8.0)
    reaction_delay_s: float = spec("s", ge=0, le=2, default=0.2)
    steering_rate_deg_s: float = spec("deg/s", gt=0, default=200.0)
    steering_max_deg: float = spec("deg", gt=0, default=60.0, doc="the wheel's lock")
    steering_ratio_deg_m: float = spec(
        "deg m", gt=0, default=600.0, doc="wheel angle per 1/m of curvature wanted"
    )
    lateral_accel_m_s2: float = spec("m/s^2", gt=0, default=1.5, doc="taken in bends")
    preview_s: float = spec("s", gt=0, default=3.0, doc="how far ahead bends slow it")
    speed_gain_per_m_s: float = spec("1/(m/s)", ge=0, default=0.15)
    speed_integral_per_m: float = spec("1/m", ge=0, default=0.05)
    brake_gain_per_m_s: float = spec("1/(m/s)", ge=0, default=0.3)
    adapt_time_constant_s: float = spec(
        "s", ge=0, default=2.0, doc="learning the steering ratio; 0 = fixed ratio"
    )
    steering_noise_deg: float = spec("deg", ge=0, default=0.2, doc="0 = exactly repeatable")
    noise_time_constant_s: float = spec("s", gt=0, default=0.5)


def load_driver(name_or_path: str) -> AutoDriverConfig:
    path = resolve("drivers", name_or_path)
    return build(AutoDriverConfig, read_toml(path), str(path))


class AutoDriver:
    def __init__(self, course: Course, config: AutoDriverConfig) -> None:
        self.course = course
        self.config = config
        # the sharpest bend within the preview from each lane sample, once for the course
        top = course.config.speed_kmh / 3.6
        n = max(int(max(config.preview_s * top, 10.0) / SAMPLE_M), 1)
        k = np.abs(course.curvature_1_m)
        k = np.concatenate([k, k[: n - 1]] if course.closed else [k, np.full(n - 1, k[-1])])
        self._k_ahead = np.lib.stride_tricks.sliding_window_view(k, n).max(axis=1)
        self.reset()

    def reset(self, seed: int = 0) -> None:
        self._rng = np.random.default_rng(seed)
        self._noise = 0.0
        delay_ticks = round(self.config.reaction_delay_s / CONTROL_TICK_S)
        self._pending: collections.deque[float] = collections.deque(
            [0.0] * delay_ticks, maxlen=delay_ticks + 1
        )
        self._wheel = 0.0
        self._throttle_integral = 0.5
        self._index: int | None = None
        self._ratio = self.config.steering_ratio_deg_m

    def step(
        self, x: float, y: float, heading: float, speed: float, yaw_rate: float = 0.0
    ) -> DriverControls:
        cfg, course = self.config, self.course
        self._index, station, _ = course.locate(x, y, self._index)
        lookahead = max(cfg.lookahead_min_m, cfg.lookahead_s * abs(speed))
        tx, ty = self._target(station + lookahead)
        bearing = math.atan2(ty - y, tx - x) - heading
        distance = max(math.hypot(tx - x, ty - y), 1e-3)
        k_wanted = 2.0 * math.sin(bearing) / distance
        lock = cfg.steering_max_deg
        self._learn_ratio(speed, yaw_rate)
        target = max(-lock, min(self._ratio * k_wanted, lock))
        self._pending.append(target)
        delayed = self._pending.popleft()
        step = cfg.steering_rate_deg_s * CONTROL_TICK_S
        self._wheel += max(-step, min(delayed - self._wheel, step))
        self._noise = self._ou_step(self._noise)
        wheel = self._wheel + self._noise
        accelerator, brake = self._speed(station, speed)
        return DriverControls(
            steering_angle_deg=wheel,
            accelerator=accelerator,
            brake=brake,
            gear=self.course.config.gear,
        )

    def _learn_ratio(self, speed: float, yaw_rate: float) -> None:
        """The wheel angle per curvature the vehicle is seen to make, learnt slowly, as a
        driver learns a vehicle: only while turning clearly, and within 1/4..4 x the
        configured ratio."""
        cfg = self.config
        if cfg.adapt_time_constant_s == 0.0 or abs(speed) < 1.0:
            return
        k_seen = yaw_rate / speed
        if abs(k_seen) < 0.005 or abs(self._wheel) < 2.0 or k_seen * self._wheel <= 0:
            return
        a = CONTROL_TICK_S / cfg.adapt_time_constant_s
        nominal = cfg.steering_ratio_deg_m
        ratio = self._ratio + a * (self._wheel / k_seen - self._ratio)
        self._ratio = min(max(ratio, 0.25 * nominal), 4.0 * nominal)

    def _ou_step(self, x: float) -> float:
        """One tick of an Ornstein-Uhlenbeck process with the configured SD and time constant."""
        cfg = self.config
        if cfg.steering_noise_deg == 0.0:
            return 0.0
        a = math.exp(-CONTROL_TICK_S / cfg.noise_time_constant_s)
        return a * x + cfg.steering_noise_deg * math.sqrt(1 - a * a) * self._rng.standard_normal()

    def _target(self, station: float) -> tuple[float, float]:
        """The lane-centre point at ``station``; past an open lane's end, straight on."""
        course = self.course
        beyond = station - course.length_m
        if course.closed or beyond <= 0.0:
            x, y = course.xy[course.index_at(station)]
            return float(x), float(y)
        th = float(course.heading_rad[-1])
        x, y = course.xy[-1]
        return float(x) + beyond * math.cos(th), float(y) + beyond * math.sin(th)

    def _speed(self, station: float, speed: float) -> tuple[float, float]:
        cfg = self.config
        top = self.course.config.speed_kmh / 3.6
        k_max = float(self._k_ahead[self.course.index_at(station)])
        target = min(top, math.sqrt(cfg.lateral_accel_m_s2 / k_max)) if k_max > 1e-6 else top
        error = target - speed
        self._throttle_integral = min(
            max(self._throttle_integral + cfg.speed_integral_per_m * error * CONTROL_TICK_S, 0.0),
            1.0,
        )
        accelerator = min(max(self._throttle_integral + cfg.speed_gain_per_m_s * error, 0.0), 1.0)
        brake = min(max(-cfg.brake_gain_per_m_s * (error + 0.5), 0.0), 1.0)
        return (0.0 if brake > 0 else accelerator), brake
