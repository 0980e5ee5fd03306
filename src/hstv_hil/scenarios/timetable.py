"""Scripted scenarios: time-tabled driver inputs and an open-loop pump command (TOML).

A scenario file::

    name = "s-manoeuvre"
    description = "..."
    duration_s = 16.0
    [initial]               # optional: speed_kmh, gear
    [channels.pump_h]       # any of accelerator, brake, gearbox_brake, pump_h
    t_s = [0.0, 2.0, 3.0]   # breakpoints, non-decreasing; linear in between, held outside
    value = [0.0, 0.0, 0.25]
    [channels.gear]         # gear changes at the given times (step, not interpolated)
    t_s = [0.0]
    value = ["3"]

Inputs are sampled once per control tick (10 ms) and held over the tick, as an ECU's output
would be: every integration step inside a tick sees the same inputs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError, build, read_toml, resolve, spec
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.model.state import N_INPUT, U

CONTROL_TICK_S = 0.01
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
    brake: Channel | None = spec(default=None)
    gearbox_brake: Channel | None = spec(default=None)
    pump_h: Channel | None = spec(default=None)
    gear: GearChannel | None = spec(default=None)


@dataclass(frozen=True)
class Initial:
    speed_kmh: float = spec("km/h", ge=-30, le=80, default=0.0)
    gear: str = spec(default="N")


_RANGES = {
    "accelerator": (0.0, 1.0),
    "brake": (0.0, 1.0),
    "gearbox_brake": (0.0, 1.0),
    "pump_h": (-1.0, 1.0),
}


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

    def initial_state(self) -> InitialState:
        return InitialState(speed_m_s=self.initial.speed_kmh / 3.6, gear=self.initial.gear)

    def check_gears(self, params: VehicleParams) -> None:
        allowed = params.gear_names()
        gears = [self.initial.gear, *(self.channels.gear.value if self.channels.gear else ())]
        for g in gears:
            if g not in allowed:
                raise ConfigError(
                    f"scenario {self.name!r}: gear {g!r} unknown; allowed: {', '.join(allowed)}"
                )

    def tick_inputs(self, params: VehicleParams) -> FloatArray:
        """One input row per 10 ms control tick over the scenario's duration."""
        self.check_gears(params)
        n = round(self.duration_s / CONTROL_TICK_S)
        t = np.arange(n) * CONTROL_TICK_S
        u = np.zeros((n, N_INPUT))
        for name, idx in (
            ("accelerator", U.ACCEL),
            ("brake", U.BRAKE),
            ("gearbox_brake", U.GB_BRAKE),
            ("pump_h", U.PUMP_H),
        ):
            ch = getattr(self.channels, name)
            if ch is not None:
                u[:, idx] = ch.sample(t)
        gears = self.channels.gear
        if gears is None:
            u[:, U.GEAR_RATIO] = params.gear_ratio(self.initial.gear)
        else:
            u[:, U.GEAR_RATIO] = [params.gear_ratio(gears.at(tk)) for tk in t]
        return u


def step_inputs(tick_inputs: FloatArray, dt_s: float) -> FloatArray:
    """Inputs per integration step of length dt_s: each step takes its tick's inputs."""
    n_ticks = tick_inputs.shape[0]
    n_steps = round(n_ticks * CONTROL_TICK_S / dt_s)
    if n_steps < 1 or abs(n_steps * dt_s - n_ticks * CONTROL_TICK_S) > 1e-9:
        raise ConfigError(
            f"dt = {dt_s}: must divide the scenario duration ({n_ticks * CONTROL_TICK_S:g} s)"
        )
    tick_of_step = np.minimum(
        np.floor(np.arange(n_steps) * dt_s / CONTROL_TICK_S + 1e-9).astype(int), n_ticks - 1
    )
    held: FloatArray = tick_inputs[tick_of_step]
    return held


def load_scenario(name_or_path: str) -> Scenario:
    path = resolve("scenarios", name_or_path)
    return build(Scenario, read_toml(path), str(path))
