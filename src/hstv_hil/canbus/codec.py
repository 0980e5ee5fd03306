"""Measurements / Command <-> CAN frames of ``hstv.dbc``, with alive counter and checksum.

The database is loaded and the messages are resolved once (``Codec()``) by cantools; the
bits are packed by ``Packer`` (cantools' own packing agrees bit for bit, and costs ten times
more per frame). Checksum (byte 7): 0xFF - ((sum of data bytes 0..6 + sum of the 4 bytes of
the 29-bit identifier) mod 256), so a payload under the wrong identifier fails too.
"""

from __future__ import annotations

import importlib.resources
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import can
import cantools
from cantools.database.can import Message as DbcMessage

from hstv_hil.signals import Command, Fault, Measurements, Mode, SensorOk

DBC_NAME = "hstv.dbc"
DRIVER, WHEELS, GYRO, COMMAND = "SIM_DriverInput", "SIM_WheelEngine", "SIM_Gyro", "ECU_Command"
SENSOR_MESSAGES = (DRIVER, WHEELS, GYRO)
TICK_S = 0.01  # every message's cycle
COUNTER_BIT = 52  # the alive counter: bits 52..55 (byte 6, high nibble) of every message
#: XCP on CAN (hstv_xcp.h): master -> ECU, ECU -> master; 11-bit, below the J1939 frames
XCP_CMD_ID, XCP_RES_ID = 0x7F0, 0x7F1
XCP_IDS = (XCP_CMD_ID, XCP_RES_ID)
FRAME_BITS = 128  # an extended 8-byte frame with stuffing, for the bus-load estimate


def bus_load_pct(frames: int, ticks: int, bitrate: int) -> float:
    """Bus load of ``frames`` over ``ticks`` 10 ms cycles (simulated time, so lock-step runs
    faster than real time report the load the same traffic has in real time)."""
    return 100.0 * frames * FRAME_BITS / (bitrate * max(ticks, 1) * TICK_S)


_WHEEL_LEFT, _WHEEL_RIGHT = int(SensorOk.WHEEL_LEFT), int(SensorOk.WHEEL_RIGHT)
_ENGINE, _GYRO = int(SensorOk.ENGINE), int(SensorOk.GYRO)
_MODES = {int(m): m for m in Mode}
_FAULTS = {int(f): f for f in Fault}  # a code this version does not know reads as none


def dbc_text() -> str:
    return importlib.resources.files("hstv_hil.canbus").joinpath(DBC_NAME).read_text()


def load_database() -> Any:
    return cantools.database.load_string(dbc_text(), database_format="dbc")


def checksum(frame_id: int, data: bytes | bytearray, id_sum: int | None = None) -> int:
    if id_sum is None:
        id_sum = sum(frame_id.to_bytes(4, "little"))
    return 0xFF - ((sum(data[:7]) + id_sum) & 0xFF)


def gear_number(gear: str) -> int:
    return -1 if gear == "R" else 0 if gear == "N" else int(gear)


def gear_name(number: int) -> str:
    return "R" if number < 0 else "N" if number == 0 else str(number)


@dataclass
class RxCounters:
    """What a receiver rejected or noticed (never raised: counted)."""

    valid: int = 0
    unknown_id: int = 0
    wrong_length: int = 0
    wrong_checksum: int = 0
    counter_jump: int = 0  # frames lost in between (accepted)
    counter_repeat: int = 0  # the same counter again: a frozen sender (rejected)
    xcp: int = 0  # XCP's frames (XCP_IDS): another protocol on the bus, not an error
    last_counter: dict[int, int] = field(default_factory=dict)

    def errors(self) -> int:
        return self.unknown_id + self.wrong_length + self.wrong_checksum + self.counter_repeat

    def summary(self) -> dict[str, int]:
        """The receiver's error counts, as the statistics and ``hil --json`` name them."""
        return {
            "checksum_errors": self.wrong_checksum,
            "counter_errors": self.counter_repeat + self.counter_jump,
            "counter_repeats": self.counter_repeat,
            "counter_jumps": self.counter_jump,
            "length_errors": self.wrong_length,
            "unknown_ids": self.unknown_id,
        }


def _raw_range(sig: Any) -> tuple[int, int]:
    """A signal's [minimum, maximum] as raw integers (its bit range where the DBC gives none)."""
    half = 1 << (sig.length - 1)
    lo, hi = (-half, half - 1) if sig.is_signed else (0, 2 * half - 1)
    if sig.minimum is not None:
        lo = round((sig.minimum - sig.offset) / sig.scale)
    if sig.maximum is not None:
        hi = round((sig.maximum - sig.offset) / sig.scale)
    return lo, hi


class Packer:
    """One DBC message's frames packed and unpacked with integer arithmetic: what cantools
    does for this DBC (little-endian integer signals, raw = round((value - offset) / scale)),
    at a fraction of the cost (a test checks that the two agree bit for bit)."""

    def __init__(self, msg: DbcMessage) -> None:
        for sig in msg.signals:
            if sig.byte_order != "little_endian" or sig.is_float:
                raise ValueError(f"{msg.name}.{sig.name}: only little-endian integer signals")
        self.name = str(msg.name)
        self.frame_id = int(msg.frame_id)
        self.length = int(msg.length)
        self.id_sum = sum(self.frame_id.to_bytes(4, "little"))
        self.fields = [
            (
                s.name,
                s.start,
                (1 << s.length) - 1,
                1 << (s.length - 1),
                s.is_signed,
                s.scale,
                s.offset,
            )
            for s in msg.signals
        ]
        # Clipping to [minimum, maximum] then rounding is rounding then clipping the raw value
        # (rounding is monotonic): the encoder clips raw integers.
        self._encoded = [
            (
                s.name,
                s.start,
                (1 << s.length) - 1,
                s.scale,
                s.offset,
                *_raw_range(s),
            )
            for s in msg.signals
            if s.name not in ("Counter", "Checksum")
        ]

    @property
    def signal_names(self) -> list[str]:
        """The signals ``frame_of`` takes, in order (the DBC's, Counter and Checksum out)."""
        return [f[0] for f in self._encoded]

    def frame_of(self, values: Sequence[float], counter: int) -> can.Message:
        """The frame of these values in ``signal_names`` order, each clipped to its signal's
        range, alive counter and checksum included (positional: the hot path)."""
        word = (counter & 0xF) << COUNTER_BIT
        for v, (_, start, mask, scale, offset, lo, hi) in zip(values, self._encoded, strict=True):
            raw = round((v - offset) / scale) if scale != 1 or offset else round(v)
            raw = lo if raw < lo else hi if raw > hi else raw
            word |= (raw & mask) << start
        data = bytearray(word.to_bytes(self.length, "little"))
        data[7] = 0xFF - ((sum(data) + self.id_sum) & 0xFF)  # byte 7 is still 0 here
        return can.Message(arbitration_id=self.frame_id, data=data, is_extended_id=True)

    def decode(self, data: bytes | bytearray) -> dict[str, float]:
        word = int.from_bytes(data, "little")
        out = {}
        for name, start, mask, sign_bit, signed, scale, offset in self.fields:
            raw = (word >> start) & mask
            if signed and raw & sign_bit:
                raw -= mask + 1
            out[name] = raw * scale + offset
        return out


class Codec:
    def __init__(self) -> None:
        self.db = load_database()
        self._packers = {m.frame_id: Packer(m) for m in self.db.messages}
        self._by_name = {m.name: self._packers[m.frame_id] for m in self.db.messages}

    def frame_id(self, name: str) -> int:
        return self._by_name[name].frame_id

    def packer(self, name: str) -> Packer:
        return self._by_name[name]

    def encode_measurements(self, m: Measurements, counter: int) -> list[can.Message]:
        ok = int(m.sensor_ok)  # plain int: IntFlag arithmetic costs microseconds a bit
        isfinite = math.isfinite

        def valid(v: float, bit: int) -> int:
            return 1 if ok & bit and isfinite(v) else 0

        wl_ok = valid(m.wheel_left_rad_s, _WHEEL_LEFT)
        wr_ok = valid(m.wheel_right_rad_s, _WHEEL_RIGHT)
        we_ok = valid(m.engine_rad_s, _ENGINE)
        yaw_ok = valid(m.yaw_rate_rad_s, _GYRO)
        packers = self._by_name
        return [  # the values in the DBC's signal order
            packers[DRIVER].frame_of(
                (
                    m.steering_angle_deg,
                    m.accelerator,
                    gear_number(m.gear),
                    1 if m.turn_in_place else 0,
                ),
                counter,
            ),
            packers[WHEELS].frame_of(
                (
                    m.wheel_left_rad_s if wl_ok else 0.0,
                    m.wheel_right_rad_s if wr_ok else 0.0,
                    m.engine_rad_s if we_ok else 0.0,
                    wl_ok,
                    wr_ok,
                    we_ok,
                    yaw_ok,
                ),
                counter,
            ),
            packers[GYRO].frame_of((m.yaw_rate_rad_s if yaw_ok else 0.0,), counter),
        ]

    def encode_command(self, c: Command, counter: int, sensor_counter: int) -> can.Message:
        return self._by_name[COMMAND].frame_of(
            (
                c.pump_h,
                c.curvature_req_1_m,
                1 if c.gearbox_brake else 0,
                int(c.mode),
                int(c.fault),
                sensor_counter & 0xF,
            ),
            counter,
        )

    def check(self, frame: can.Message, rx: RxCounters) -> tuple[str, dict[str, float]] | None:
        """The message name and its signals, or None (and a counter) if the frame is bad."""
        packer = self._packers.get(frame.arbitration_id) if frame.is_extended_id else None
        if packer is None and not frame.is_extended_id and frame.arbitration_id in XCP_IDS:
            rx.xcp += 1
            return None
        if packer is None:
            rx.unknown_id += 1
            return None
        data = frame.data
        if len(data) != packer.length:
            rx.wrong_length += 1
            return None
        if data[7] != checksum(packer.frame_id, data, packer.id_sum):
            rx.wrong_checksum += 1
            return None
        counter = data[6] >> 4
        last = rx.last_counter.get(packer.frame_id)
        if last is not None:
            if counter == last:
                rx.counter_repeat += 1
                return None
            if counter != (last + 1) & 0xF:
                rx.counter_jump += 1
        rx.last_counter[packer.frame_id] = counter
        rx.valid += 1
        return packer.name, packer.decode(data)

    @staticmethod
    def measurements(
        driver: dict[str, float], wheels: dict[str, float], gyro: dict[str, float]
    ) -> Measurements:
        ok = (
            (_WHEEL_LEFT if wheels["WheelLeftValid"] else 0)
            | (_WHEEL_RIGHT if wheels["WheelRightValid"] else 0)
            | (_ENGINE if wheels["EngineValid"] else 0)
            | (_GYRO if wheels["GyroValid"] else 0)
        )
        return Measurements(
            steering_angle_deg=float(driver["SteeringAngle"]),
            turn_in_place=bool(driver["TurnInPlace"]),
            gear=gear_name(int(driver["Gear"])),
            accelerator=float(driver["Accelerator"]),
            wheel_left_rad_s=float(wheels["WheelSpeedLeft"]),
            wheel_right_rad_s=float(wheels["WheelSpeedRight"]),
            engine_rad_s=float(wheels["EngineSpeed"]),
            yaw_rate_rad_s=float(gyro["YawRate"]),
            sensor_ok=ok,
        )

    @staticmethod
    def command(values: dict[str, float]) -> Command:
        return Command(
            pump_h=float(values["PumpCommand"]),
            gearbox_brake=bool(values["GearboxBrake"]),
            mode=_MODES.get(int(values["Mode"]), Mode.STRAIGHT),
            fault=_FAULTS.get(int(values["Fault"]), Fault.NONE),
            curvature_req_1_m=float(values["CurvatureReq"]),
        )
