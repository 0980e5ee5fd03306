"""Fault injection on the simulator's side of the bus (config ``[[inject]]`` or ``--inject``).

Each rule acts on one message (or a sensor) over a time window [start_s, end_s):

- ``drop``: the frame is not sent (SIM_*) or not delivered (ECU_Command);
- ``delay``: the frame is held back ``ticks`` ticks (an ECU_Command counted from the tick
  of the set it answers: applied ``ticks`` old however late in its period it came);
- ``corrupt``: ``what`` = ``checksum`` (byte 7 flipped), ``length`` (7 bytes), ``counter``
  (the alive counter repeated);
- ``freeze``: the last frame before the window is sent again unchanged (payload and counter);
- ``garbage``: a burst of ``count`` random frames with random identifiers and lengths each tick;
- ``stuck_sensor`` / ``dead_sensor``: ``sensor`` = ``wheel_left`` | ``wheel_right`` |
  ``engine``: the value frozen at its first value in the window, or marked invalid;
- ``set_sensor`` / ``offset_sensor``: the sensor reads ``value`` (rad/s), or its value plus
  ``value`` (an out-of-range or an implausible reading).
"""

from __future__ import annotations

import dataclasses
import random
import typing
from collections.abc import Sequence
from dataclasses import dataclass

import can

from hstv_hil.canbus.codec import COMMAND, SENSOR_MESSAGES, TICK_S, bus_load_pct, checksum
from hstv_hil.config import ConfigError, build, spec
from hstv_hil.signals import Measurements, SensorOk

KINDS = (
    "drop",
    "delay",
    "corrupt",
    "freeze",
    "garbage",
    "stuck_sensor",
    "dead_sensor",
    "set_sensor",
    "offset_sensor",
)
SENSORS = {
    "wheel_left": ("wheel_left_rad_s", SensorOk.WHEEL_LEFT),
    "wheel_right": ("wheel_right_rad_s", SensorOk.WHEEL_RIGHT),
    "engine": ("engine_rad_s", SensorOk.ENGINE),
}


@dataclass(frozen=True)
class InjectRule:
    kind: str = spec(doc=", ".join(KINDS))
    start_s: float = spec("s", ge=0, default=0.0)
    end_s: float = spec("s", gt=0, default=1e9)
    message: str = spec(default="", doc="SIM_DriverInput, SIM_WheelEngine, SIM_Gyro, ECU_Command")
    ticks: int = spec("ticks", ge=1, default=5, doc="delay")
    what: str = spec(default="checksum", doc="corrupt: checksum | length | counter")
    count: int = spec("frames", ge=1, le=100, default=20, doc="garbage")
    sensor: str = spec(default="", doc="stuck_sensor / dead_sensor / set_sensor / offset_sensor")
    value: float = spec("rad/s", ge=-1000, le=1000, default=0.0, doc="set / offset_sensor")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"kind = {self.kind!r}: must be one of {', '.join(KINDS)}")
        frames = (*SENSOR_MESSAGES, COMMAND)
        if self.kind in ("drop", "delay", "corrupt", "freeze") and self.message not in frames:
            raise ConfigError(f"message = {self.message!r}: must be one of {', '.join(frames)}")
        if self.kind.endswith("_sensor") and self.sensor not in SENSORS:
            raise ConfigError(f"sensor = {self.sensor!r}: must be one of {', '.join(SENSORS)}")
        if self.what not in ("checksum", "length", "counter"):
            raise ConfigError(f"what = {self.what!r}: must be checksum, length or counter")
        if self.end_s <= self.start_s:
            raise ConfigError(f"end_s = {self.end_s}: must be > start_s ({self.start_s})")

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.end_s


def parse_rule(text: str) -> InjectRule:
    """``kind:key=value,key=value`` (the CLI's ``--inject``), e.g.
    ``drop:message=ECU_Command,start_s=2,end_s=2.1``."""
    kind, _, rest = text.partition(":")
    fields: dict[str, object] = {"kind": kind}
    types = typing.get_type_hints(InjectRule)
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq or key not in types:
            raise ConfigError(f"--inject {text!r}: {item!r} is not key=value with a known key")
        if key in fields:
            raise ConfigError(f"--inject {text!r}: {key} is given twice")
        try:
            fields[key] = types[key](value)
        except ValueError:
            raise ConfigError(f"--inject {text!r}: {key} = {value!r} is not a number") from None
    return build(InjectRule, fields, f"--inject {text!r}")  # types and ranges checked


def bus_load_warning(rules: Sequence[InjectRule], bitrate: int) -> str | None:
    """A line when the garbage rules put more on the bus than it can carry in a 10 ms cycle
    (the four frames of the link plus every burst at once): injected, the frames queue up
    or are lost, which tests the adapter rather than the ECU."""
    burst = sum(r.count for r in rules if r.kind == "garbage")
    load = bus_load_pct(4 + burst, 1, bitrate)
    if not burst or load <= 100.0:
        return None
    return (
        f"--inject garbage: {burst} frames a tick plus the link's 4 is {load:.0f} % of a "
        f"{bitrate // 1000} kbit/s bus: more than it carries in 10 ms (frames will queue or "
        "be lost)"
    )


class Injector:
    """Applies the rules to the simulator's outgoing frames, incoming commands and sensors."""

    def __init__(self, rules: Sequence[InjectRule], names_by_id: dict[int, str], seed: int = 1):
        self.rules = list(rules)
        self._names = names_by_id
        self._rng = random.Random(seed)
        # (release tick, frame), one queue per direction
        self._held: dict[bool, list[tuple[int, can.Message]]] = {True: [], False: []}
        self._frozen: dict[str, can.Message] = {}
        self._stuck: dict[str, float] = {}
        self.injected = 0

    def sensors(self, m: Measurements, t: float) -> Measurements:
        for r in self.rules:
            if not r.kind.endswith("_sensor"):
                continue
            name, bit = SENSORS[r.sensor]
            if not r.active(t):
                self._stuck.pop(r.sensor, None)
                continue
            self.injected += 1
            if r.kind == "dead_sensor":
                m = dataclasses.replace(m, sensor_ok=m.sensor_ok & ~bit)
            elif r.kind in ("set_sensor", "offset_sensor"):
                value = r.value + (getattr(m, name) if r.kind == "offset_sensor" else 0.0)
                m = dataclasses.replace(m, **{name: value})  # type: ignore[arg-type]
            else:
                value = self._stuck.setdefault(r.sensor, getattr(m, name))
                m = dataclasses.replace(m, **{name: value})  # type: ignore[arg-type]
        return m

    def frames(
        self,
        frames: list[can.Message],
        tick: int,
        outgoing: bool,
        due: Sequence[int] | None = None,
    ) -> list[can.Message]:
        """The frames to put on the bus this tick (outgoing) or to deliver (incoming).
        ``due``: the tick each incoming frame belongs to, where that is not this one: an
        answer counts from the set it answers (the tick it is on time for), so that an
        ECU's own latency within its period neither moves it into a fault's window nor
        adds to a delay."""
        out: list[can.Message] = []
        for i, frame in enumerate(frames):
            own = tick if due is None else due[i]
            out.extend(self._one(frame, own * TICK_S, own, outgoing))
        held = self._held[outgoing]
        out.extend(f for release, f in held if release <= tick)
        self._held[outgoing] = [(r, f) for r, f in held if r > tick]
        if outgoing:
            for r in self.rules:
                if r.kind == "garbage" and r.active(tick * TICK_S):
                    out.extend(self._garbage(r.count))
        return out

    def _one(self, frame: can.Message, t: float, tick: int, outgoing: bool) -> list[can.Message]:
        name = self._names.get(frame.arbitration_id, "")
        for r in self.rules:
            if r.message != name:
                continue
            if not r.active(t):
                if r.kind == "freeze":
                    self._frozen[name] = frame
                continue
            self.injected += 1
            if r.kind == "drop":
                return []
            if r.kind == "delay":
                self._held[outgoing].append((tick + r.ticks, frame))
                return []
            if r.kind == "freeze":
                return [self._frozen.get(name, frame)]
            if r.kind == "corrupt":
                return [_corrupt(frame, r.what, self._frozen.get("_last_" + name))]
        self._frozen["_last_" + name] = frame
        return [frame]

    def _garbage(self, n: int) -> list[can.Message]:
        rng = self._rng
        return [
            can.Message(
                arbitration_id=rng.getrandbits(29),
                data=bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 8))),
                is_extended_id=True,
            )
            for _ in range(n)
        ]


def _corrupt(frame: can.Message, what: str, previous: can.Message | None) -> can.Message:
    data = bytearray(frame.data)
    if what == "checksum":
        data[7] ^= 0x5A
    elif what == "length":
        data = data[:7]
    elif previous is not None:  # counter: repeat the previous frame's counter
        data[6] = (data[6] & 0x0F) | (previous.data[6] & 0xF0)
        data[7] = checksum(frame.arbitration_id, data)
    return can.Message(arbitration_id=frame.arbitration_id, data=bytes(data), is_extended_id=True)
