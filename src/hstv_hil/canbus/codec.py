"""Measurements / Command <-> CAN frames of ``hstv.dbc``, with alive counter and checksum.

The database is loaded and the messages are resolved once (``Codec()``); encoding and decoding
are cantools' own. Checksum (byte 7): 0xFF - ((sum of data bytes 0..6 + sum of the 4 bytes
of the 29-bit identifier) mod 256), so a payload under the wrong identifier fails too.
"""

from __future__ import annotations

import importlib.resources
import math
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
FRAME_BITS = 128  # an extended 8-byte frame with stuffing, for the bus-load estimate


def bus_load_pct(frames: int, ticks: int, bitrate: int) -> float:
    """Bus load of ``frames`` over ``ticks`` 10 ms cycles (simulated time, so lock-step runs
    faster than real time report the load the same traffic has in real time)."""
    return 100.0 * frames * FRAME_BITS / (bitrate * max(ticks, 1) * TICK_S)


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
    last_counter: dict[int, int] = field(default_factory=dict)

    def errors(self) -> int:
        return self.unknown_id + self.wrong_length + self.wrong_checksum + self.counter_repeat


class Codec:
    def __init__(self) -> None:
        self.db = load_database()
        self.messages: dict[str, DbcMessage] = {m.name: m for m in self.db.messages}
        self.by_id: dict[int, DbcMessage] = {m.frame_id: m for m in self.db.messages}
        self._ranges = {
            (m.name, s.name): (s.minimum, s.maximum) for m in self.db.messages for s in m.signals
        }
        self._id_sums = {
            m.frame_id: sum(m.frame_id.to_bytes(4, "little")) for m in self.db.messages
        }

    def frame_id(self, name: str) -> int:
        return int(self.messages[name].frame_id)

    def _frame(self, name: str, values: dict[str, float], counter: int) -> can.Message:
        msg = self.messages[name]
        ranges = self._ranges
        for key, v in values.items():
            lo, hi = ranges[(name, key)]
            values[key] = lo if v < lo else hi if v > hi else v
        values["Counter"] = counter & 0xF
        values["Checksum"] = 0
        data = bytearray(msg.encode(values, strict=False))
        data[7] = checksum(msg.frame_id, data, self._id_sums[msg.frame_id])
        return can.Message(arbitration_id=msg.frame_id, data=data, is_extended_id=True)

    def encode_measurements(self, m: Measurements, counter: int) -> list[can.Message]:
        ok = m.sensor_ok

        def finite(v: float, bit: SensorOk) -> tuple[float, int]:
            return (v, 1) if math.isfinite(v) and ok & bit else (0.0, 0)

        wl, wl_ok = finite(m.wheel_left_rad_s, SensorOk.WHEEL_LEFT)
        wr, wr_ok = finite(m.wheel_right_rad_s, SensorOk.WHEEL_RIGHT)
        we, we_ok = finite(m.engine_rad_s, SensorOk.ENGINE)
        yaw, yaw_ok = finite(m.yaw_rate_rad_s, SensorOk.GYRO)
        return [
            self._frame(
                DRIVER,
                {
                    "SteeringAngle": m.steering_angle_deg,
                    "Accelerator": m.accelerator,
                    "Gear": gear_number(m.gear),
                    "TurnInPlace": int(m.turn_in_place),
                },
                counter,
            ),
            self._frame(
                WHEELS,
                {
                    "WheelSpeedLeft": wl,
                    "WheelSpeedRight": wr,
                    "EngineSpeed": we,
                    "WheelLeftValid": wl_ok,
                    "WheelRightValid": wr_ok,
                    "EngineValid": we_ok,
                    "GyroValid": yaw_ok,
                },
                counter,
            ),
            self._frame(GYRO, {"YawRate": yaw}, counter),
        ]

    def encode_command(self, c: Command, counter: int, sensor_counter: int) -> can.Message:
        return self._frame(
            COMMAND,
            {
                "PumpCommand": c.pump_h,
                "CurvatureReq": c.curvature_req_1_m,
                "GearboxBrake": int(c.gearbox_brake),
                "Mode": int(c.mode),
                "Fault": int(c.fault),
                "SensorCounter": sensor_counter & 0xF,
            },
            counter,
        )

    def check(self, frame: can.Message, rx: RxCounters) -> tuple[str, dict[str, float]] | None:
        """The message name and its signals, or None (and a counter) if the frame is bad."""
        msg = self.by_id.get(frame.arbitration_id) if frame.is_extended_id else None
        if msg is None:
            rx.unknown_id += 1
            return None
        data = frame.data
        if len(data) != msg.length:
            rx.wrong_length += 1
            return None
        if data[7] != checksum(msg.frame_id, data, self._id_sums[msg.frame_id]):
            rx.wrong_checksum += 1
            return None
        counter = data[6] >> 4
        last = rx.last_counter.get(msg.frame_id)
        if last is not None:
            if counter == last:
                rx.counter_repeat += 1
                return None
            if counter != (last + 1) & 0xF:
                rx.counter_jump += 1
        rx.last_counter[msg.frame_id] = counter
        rx.valid += 1
        values = msg.decode(bytes(data), decode_choices=False)
        return msg.name, values  # type: ignore[return-value]  # plain numbers here

    @staticmethod
    def measurements(
        driver: dict[str, float], wheels: dict[str, float], gyro: dict[str, float]
    ) -> Measurements:
        ok = SensorOk.NONE
        for key, bit in (
            ("WheelLeftValid", SensorOk.WHEEL_LEFT),
            ("WheelRightValid", SensorOk.WHEEL_RIGHT),
            ("EngineValid", SensorOk.ENGINE),
            ("GyroValid", SensorOk.GYRO),
        ):
            if wheels[key]:
                ok |= bit
        return Measurements(
            steering_angle_deg=float(driver["SteeringAngle"]),
            turn_in_place=bool(driver["TurnInPlace"]),
            gear=gear_name(int(driver["Gear"])),
            accelerator=float(driver["Accelerator"]),
            wheel_left_rad_s=float(wheels["WheelSpeedLeft"]),
            wheel_right_rad_s=float(wheels["WheelSpeedRight"]),
            engine_rad_s=float(wheels["EngineSpeed"]),
            yaw_rate_rad_s=float(gyro["YawRate"]),
            sensor_ok=int(ok),
        )

    @staticmethod
    def command(values: dict[str, float]) -> Command:
        fault = int(values["Fault"])
        return Command(
            pump_h=float(values["PumpCommand"]),
            gearbox_brake=bool(values["GearboxBrake"]),
            mode=Mode(int(values["Mode"])),
            fault=Fault.from_code(fault) or Fault.NONE,
            curvature_req_1_m=float(values["CurvatureReq"]),
        )
