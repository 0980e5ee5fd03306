"""Scripted scenarios: time-tabled driver inputs, with either a scripted (open-loop) pump
command or a steering-wheel angle for a controller to turn into one (TOML).

A scenario file::

    name = "s-manoeuvre"
    description = "..."
    duration_s = 16.0
    [initial]               # optional: speed_kmh, gear
    [channels.pump_h]       # accelerator, brake, and either pump_h / gearbox_brake (open
                            # loop) or steering_deg / turn_in_place (closed loop)
    t_s = [0.0, 2.0, 3.0]   # breakpoints, non-decreasing; linear in between, held outside
    value = [0.0, 0.0, 0.25]
    [channels.gear]         # gear changes at the given times (step, not interpolated);
    t_s = [0.0]             # "auto": the vehicle's gear for the target (or initial) speed
    value = ["3"]
    [channels.speed_kmh]    # instead of accelerator: a target speed held by a speed keeper
    t_s = [0.0]             # (scenarios/speed_keeper.py), so that the manoeuvre means the
    value = [30.0]          # same on any vehicle

Inputs are sampled once per control tick (10 ms) and held over the tick, as an ECU's output
would be: every integration step inside a tick sees the same inputs.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError, load, spec
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.model.state import N_INPUT, U

CONTROL_TICK_S = 0.01
AUTO_GEAR = "auto"
FloatArray = npt.NDArray[np.float64]


def _check_times(t_s: tuple[float, ...], n_values: int) -> None:
    if len(t_s) == 0 or len(t_s) != n_values:
        raise ConfigError(
            f"t_s and value need the same, non-zero length; got {len(t_s)} and {n_values}"
        )
    if any(b < a for a, b in itertools.pairwise(t_s)):
        raise ConfigError(f"t_s = {list(t_s)}: must be non-decreasing")


@dataclass(frozen=True)
class Channel:
    t_s: tuple[float, ...] = spec("s", ge=0)
    value: tuple[float, ...] = spec()

    def __post_init__(self) -> None:
        _check_times(self.t_s, len(self.value))

    def sample(self, t: FloatArray) -> FloatArray:
        return np.interp(t, self.t_s, self.value)


@dataclass(frozen=True)
class GearChannel:
    t_s: tuple[float, ...] = spec("s", ge=0)
    value: tuple[str, ...] = spec()

    def __post_init__(self) -> None:
        _check_times(self.t_s, len(self.value))

    def at(self, t: float) -> str:
        i = int(np.searchsorted(self.t_s, t, side="right")) - 1
        return self.value[max(i, 0)]


@dataclass(frozen=True)
class Channels:
    accelerator: Channel | None = spec(default=None)
    speed_kmh: Channel | None = spec(default=None, doc="target speed for the speed keeper")
    brake: Channel | None = spec(default=None)
    gearbox_brake: Channel | None = spec(default=None)
    pump_h: Channel | None = spec(default=None)
    steering_deg: Channel | None = spec(default=None, doc="closed loop: steering-wheel angle")
    turn_in_place: Channel | None = spec(default=None, doc="closed loop: button, > 0.5 = held")
    gear: GearChannel | None = spec(default=None)


@dataclass(frozen=True)
class Initial:
    speed_kmh: float = spec("km/h", ge=-30, le=80, default=0.0)
    gear: str = spec(default="N")


_RANGES = {
    "accelerator": (0.0, 1.0),
    "speed_kmh": (-30.0, 120.0),
    "brake": (0.0, 1.0),
    "gearbox_brake": (0.0, 1.0),
    "pump_h": (-1.0, 1.0),
    "steering_deg": (-720.0, 720.0),
    "turn_in_place": (0.0, 1.0),
}
# Channels only the open loop (a scripted pump) or only the closed loop (a controller) can use.
OPEN_LOOP_CHANNELS = ("pump_h", "gearbox_brake")
CLOSED_LOOP_CHANNELS = ("steering_deg", "turn_in_place")


@dataclass(frozen=True)
class DriverTimeline:
    """The driver's inputs per 10 ms tick, for a run with a controller in the loop."""

    t_s: FloatArray
    accelerator: FloatArray
    brake: FloatArray
    steering_deg: FloatArray
    turn_in_place: npt.NDArray[np.bool_]
    gear: tuple[str, ...]
    target_speed_m_s: FloatArray  # NaN where the accelerator channel is followed instead

    def truncated(self, n: int) -> DriverTimeline:
        """The first n ticks."""
        return DriverTimeline(
            t_s=self.t_s[:n],
            accelerator=self.accelerator[:n],
            brake=self.brake[:n],
            steering_deg=self.steering_deg[:n],
            turn_in_place=self.turn_in_place[:n],
            gear=self.gear[:n],
            target_speed_m_s=self.target_speed_m_s[:n],
        )


@dataclass(frozen=True)
class Scenario:
    name: str = spec()
    duration_s: float = spec("s", gt=0, le=3600)
    description: str = spec(default="")
    initial: Initial = spec(default=Initial())
    channels: Channels = spec(default=Channels())

    def __post_init__(self) -> None:
        for name, (lo, hi) in _RANGES.items():
            ch = getattr(self.channels, name)
            if ch is not None and not all(lo <= v <= hi for v in ch.value):
                raise ConfigError(
                    f"channels.{name}.value = {list(ch.value)}: each must be in [{lo}, {hi}]"
                )
        open_ = [n for n in OPEN_LOOP_CHANNELS if getattr(self.channels, n) is not None]
        closed = [n for n in CLOSED_LOOP_CHANNELS if getattr(self.channels, n) is not None]
        if self.channels.speed_kmh is not None and self.channels.accelerator is not None:
            raise ConfigError(
                "channels: accelerator and speed_kmh cannot be mixed: the speed keeper works "
                "the accelerator"
            )
        if open_ and closed:
            raise ConfigError(
                f"channels: {', '.join(open_)} (scripted pump) and {', '.join(closed)} (for a "
                "controller) cannot be mixed: the controller commands the pump and gearbox brake"
            )

    @property
    def needs_controller(self) -> bool:
        """The scenario steers with the steering wheel, so a controller must close the loop."""
        return any(getattr(self.channels, n) is not None for n in CLOSED_LOOP_CHANNELS)

    def initial_state(self, params: VehicleParams) -> InitialState:
        return InitialState(speed_m_s=self.initial.speed_kmh / 3.6, gear=self.initial_gear(params))

    @property
    def holds_speed(self) -> bool:
        """A speed keeper works the accelerator (the inputs depend on the vehicle's speed)."""
        return self.channels.speed_kmh is not None

    def check_gears(self, params: VehicleParams) -> None:
        allowed = (*params.gear_names(), AUTO_GEAR)
        gears = [self.initial.gear, *(self.channels.gear.value if self.channels.gear else ())]
        for g in gears:
            if g not in allowed:
                raise ConfigError(
                    f"scenario {self.name!r}: gear {g!r} unknown; allowed: {', '.join(allowed)}"
                )

    def initial_gear(self, params: VehicleParams) -> str:
        return self._resolve(self.initial.gear, self.initial.speed_kmh, params)

    def _resolve(self, gear: str, speed_kmh: float, params: VehicleParams) -> str:
        return params.gear_for_speed(speed_kmh / 3.6) if gear == AUTO_GEAR else gear

    def tick_times(self) -> FloatArray:
        n = round(self.duration_s / CONTROL_TICK_S)
        return np.arange(n, dtype=np.float64) * CONTROL_TICK_S

    def _sample(self, name: str, t: FloatArray) -> FloatArray:
        ch = getattr(self.channels, name)
        return np.zeros_like(t) if ch is None else ch.sample(t)

    def _gears(self, t: FloatArray, params: VehicleParams) -> list[str]:
        gears = self.channels.gear
        speed = self.channels.speed_kmh
        speeds = speed.sample(t) if speed is not None else np.full(t.shape, self.initial.speed_kmh)
        return [
            self._resolve(self.initial.gear if gears is None else gears.at(tk), v, params)
            for tk, v in zip(t, speeds, strict=True)
        ]

    def driver_timeline(self, params: VehicleParams) -> DriverTimeline:
        """The driver's inputs per tick (closed loop: the controller makes pump and brake)."""
        self.check_gears(params)
        t = self.tick_times()
        return DriverTimeline(
            t_s=t,
            accelerator=self._sample("accelerator", t),
            brake=self._sample("brake", t),
            steering_deg=self._sample("steering_deg", t),
            turn_in_place=self._sample("turn_in_place", t) > 0.5,
            gear=tuple(self._gears(t, params)),
            target_speed_m_s=(
                self.channels.speed_kmh.sample(t) / 3.6
                if self.channels.speed_kmh is not None
                else np.full(t.shape, np.nan)
            ),
        )

    def scripted_actuators(self) -> tuple[FloatArray, FloatArray]:
        """Open loop: the scripted pump command and gearbox brake per tick."""
        t = self.tick_times()
        return self._sample("pump_h", t), self._sample("gearbox_brake", t)

    def tick_inputs(self, params: VehicleParams) -> FloatArray:
        """One input row per 10 ms control tick over the scenario's duration (open loop)."""
        if self.needs_controller:
            raise ConfigError(
                f"scenario {self.name!r} steers with steering_deg: run it with a controller "
                "(--controller in-process)"
            )
        if self.holds_speed:
            raise ConfigError(
                f"scenario {self.name!r} holds a target speed: its pedal depends on the "
                "vehicle's speed, so it runs tick by tick (closedloop.run_open_loop)"
            )
        self.check_gears(params)
        t = self.tick_times()
        n = t.shape[0]
        u = np.zeros((n, N_INPUT))
        for name, idx in (
            ("accelerator", U.ACCEL),
            ("brake", U.BRAKE),
            ("gearbox_brake", U.GB_BRAKE),
            ("pump_h", U.PUMP_H),
        ):
            u[:, idx] = self._sample(name, t)
        u[:, U.GEAR_RATIO] = [params.gear_ratio(g) for g in self._gears(t, params)]
        u[:, U.ENGINE_ON] = 1.0
        return u


def load_scenario(name_or_path: str, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """A shipped file by name or a path; ``overrides``: fields set by dotted name."""
    return load(Scenario, "scenarios", name_or_path, overrides)
