"""Real steering wheels and joysticks through SDL2 (PySDL2; the ``joystick`` extra).

The mapping (which axis steers, which pedals, which buttons) and the calibration (centre,
range, dead zone, invert) live in ``configs/joystick/*.toml``; the calibration dialog writes
them. Devices may come and go while the window runs (SDL's device events): unplugged, the
keyboard and mouse drive as before; plugged in again, the wheel takes over.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from hstv_hil.config import ConfigError, build, read_toml, resolve, spec

AXIS_MAX = 32767.0


@dataclass(frozen=True)
class AxisMap:
    axis: int = spec("", ge=0, default=0)
    centre: float = spec("raw", ge=-32768, le=32767, default=0.0)
    half_range: float = spec("raw", gt=0, le=65535, default=32767.0)
    dead_zone: float = spec("", ge=0, lt=1, default=0.02, doc="fraction of the range")
    invert: bool = spec(default=False)

    def _unit(self, raw: float) -> float:
        """The raw value as a fraction of the half range from the centre, inverted if so."""
        u = (raw - self.centre) / self.half_range
        return -u if self.invert else u

    def value(self, raw: float) -> float:
        """-1..1 (steering) from a raw axis value."""
        u = self._unit(raw)
        if abs(u) <= self.dead_zone:
            return 0.0
        u = (abs(u) - self.dead_zone) / (1.0 - self.dead_zone) * (1 if u > 0 else -1)
        return max(-1.0, min(1.0, u))

    def pedal(self, raw: float) -> float:
        """0..1 (a pedal) from a raw axis value: released at centre - half_range (no dead
        zone: the centre is half-way down a pedal, not a rest position)."""
        return max(0.0, min(1.0, (self._unit(raw) + 1.0) / 2.0))


@dataclass(frozen=True)
class JoystickConfig:
    device: str = spec(default="", doc="part of the device name to use; empty: the first")
    steering: AxisMap = spec(default=AxisMap())
    steering_lock_deg: float = spec("deg", gt=0, le=1080, default=90.0, doc="angle at full axis")
    accelerator: AxisMap | None = spec(default=None)
    brake: AxisMap | None = spec(default=None)
    gear_up_button: int = spec("", ge=-1, default=-1, doc="-1: none")
    gear_down_button: int = spec("", ge=-1, default=-1)
    turn_in_place_button: int = spec("", ge=-1, default=-1)


def load_joystick_config(name_or_path: str) -> JoystickConfig:
    path = resolve("joystick", name_or_path)
    return build(JoystickConfig, read_toml(path), str(path))


def _axis_toml(name: str, a: AxisMap) -> str:
    return (
        f"[{name}]\naxis = {a.axis}\ncentre = {a.centre:.1f}\nhalf_range = {a.half_range:.1f}\n"
        f"dead_zone = {a.dead_zone:.3f}\ninvert = {str(a.invert).lower()}\n"
    )


def save_joystick_config(config: JoystickConfig, path: Path) -> None:
    text = (
        "# Written by hstv-hil's wheel calibration dialog.\n"
        f'device = "{config.device}"\nsteering_lock_deg = {config.steering_lock_deg:.1f}\n'
        f"gear_up_button = {config.gear_up_button}\ngear_down_button = {config.gear_down_button}\n"
        f"turn_in_place_button = {config.turn_in_place_button}\n\n"
        + _axis_toml("steering", config.steering)
        + "".join(
            "\n" + _axis_toml(n, a)
            for n, a in (("accelerator", config.accelerator), ("brake", config.brake))
            if a is not None
        )
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


@dataclass(frozen=True)
class WheelState:
    steering_deg: float
    accelerator: float | None
    brake: float | None
    pressed: frozenset[int]  # buttons that went down since the last poll
    held: frozenset[int]
    raw_axes: tuple[float, ...]


class Joystick:
    """The first matching SDL2 joystick, opened and closed as devices come and go."""

    def __init__(self, config: JoystickConfig) -> None:
        try:
            import sdl2
        except ImportError as exc:
            raise ConfigError(
                f"joystick support needs the joystick extra ({exc}): "
                "pip install 'hstv-hil[joystick]'"
            ) from None
        self.sdl = sdl2
        self.config = config
        if sdl2.SDL_Init(sdl2.SDL_INIT_JOYSTICK) != 0:
            raise ConfigError(f"SDL2 joystick init failed: {sdl2.SDL_GetError().decode()}")
        self._js = None
        self._held: frozenset[int] = frozenset()
        self.name = ""
        self._open_first()

    def _open_first(self) -> None:
        sdl = self.sdl
        for i in range(sdl.SDL_NumJoysticks()):
            name = (sdl.SDL_JoystickNameForIndex(i) or b"").decode(errors="replace")
            if self.config.device.lower() in name.lower():
                self._js = sdl.SDL_JoystickOpen(i)
                self.name = name
                return

    @property
    def connected(self) -> bool:
        return self._js is not None and bool(self.sdl.SDL_JoystickGetAttached(self._js))

    def set_config(self, config: JoystickConfig) -> None:
        self.config = config

    def poll(self) -> WheelState | None:
        """The wheel now, or None without a device (hot-plug handled here)."""
        sdl = self.sdl
        sdl.SDL_JoystickUpdate()
        if self._js is not None and not sdl.SDL_JoystickGetAttached(self._js):
            sdl.SDL_JoystickClose(self._js)
            self._js, self.name = None, ""
        if self._js is None:
            self._open_first()
            if self._js is None:
                return None
        js, cfg = self._js, self.config
        axes = tuple(
            float(sdl.SDL_JoystickGetAxis(js, i)) for i in range(sdl.SDL_JoystickNumAxes(js))
        )
        buttons = frozenset(
            i for i in range(sdl.SDL_JoystickNumButtons(js)) if sdl.SDL_JoystickGetButton(js, i)
        )
        pressed, self._held = buttons - self._held, buttons

        def axis(a: AxisMap | None) -> float | None:
            return None if a is None or a.axis >= len(axes) else a.pedal(axes[a.axis])

        steer = cfg.steering
        steering = steer.value(axes[steer.axis]) if steer.axis < len(axes) else 0.0
        return WheelState(
            steering_deg=steering * cfg.steering_lock_deg,
            accelerator=axis(cfg.accelerator),
            brake=axis(cfg.brake),
            pressed=pressed,
            held=buttons,
            raw_axes=axes,
        )


def calibrated(
    config: JoystickConfig, centre: float, extreme: float, dead_zone: float, invert: bool
) -> JoystickConfig:
    """The config with the steering axis calibrated: centre (raw, wheel straight), extreme
    (the largest raw deviation seen at full lock either way)."""
    half = max(abs(extreme - centre), 1.0)
    steering = replace(
        config.steering, centre=centre, half_range=half, dead_zone=dead_zone, invert=invert
    )
    return replace(config, steering=steering)
