"""The bus log (``--log F.blf`` / ``.asc`` / ``.log``): python-can's writers, flushed to disk
at least every ``FLUSH_S`` so that a killed run loses at most that much of the log; and its
decoding through the DBC for ``hstv-hil replay``.

python-can's BLF writer keeps frames in memory until a 128 KiB container is full (about
8 000 frames, 20 s of this bus); here each flush closes a container early, which costs a few
bytes of header and one small zlib call.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import numpy.typing as npt

from hstv_hil.canbus.codec import COMMAND, SENSOR_MESSAGES, Codec, RxCounters
from hstv_hil.config import ConfigError
from hstv_hil.signals import Fault

FloatArray = npt.NDArray[np.float64]

FLUSH_S = 0.5


class BusLog(can.Listener):
    """A python-can writer for ``path`` (by suffix), flushed every ``FLUSH_S`` (wall clock)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)  # as the recorders do (--record)
        self.writer = can.Logger(str(path))
        self._next_flush = time.monotonic() + FLUSH_S

    def on_message_received(self, msg: can.Message) -> None:
        self.writer.on_message_received(msg)
        now = time.monotonic()
        if now >= self._next_flush:
            self._next_flush = now + FLUSH_S
            self.flush()

    def flush(self) -> None:
        if isinstance(self.writer, can.BLFWriter):
            self.writer._flush()
        file = getattr(self.writer, "file", None)
        if file is not None and not file.closed:
            file.flush()

    def stop(self) -> None:
        self.writer.stop()


BUS_LOG_SUFFIXES = (".blf", ".asc", ".log")
# DBC signal -> the recording's channel name, so that a bus log summarises and plots like one
CHANNEL_OF = {
    "SteeringAngle": "steering_angle_deg",
    "Accelerator": "accelerator",
    "Gear": "gear",
    "TurnInPlace": "turn_in_place",
    "WheelSpeedLeft": "drive_wheel_left_rad_s",
    "WheelSpeedRight": "drive_wheel_right_rad_s",
    "EngineSpeed": "engine_rad_s",
    "YawRate": "yaw_rate_rad_s",
    "PumpCommand": "pump_h_cmd",
    "CurvatureReq": "curvature_req_1_m",
    "GearboxBrake": "gearbox_brake_cmd",
    "Mode": "mode",
    "Fault": "fault",
}


@dataclass(frozen=True)
class DecodedLog:
    """A bus log decoded through the DBC: one row per sensor set the simulator sent (t_s from
    the first), with the ECU's answer to that set (nan where none came) and ``answer_ms``, how
    long after the set it came."""

    columns: dict[str, FloatArray]
    frames: dict[str, int]  # per message name, and "bad" (checksum / length) and "unknown"
    excess: int  # further answers to a set already answered
    torn: str = ""  # why reading stopped before the end of the file ('' if it did not)

    @property
    def answered(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.columns["answer_ms"])))


def read_bus_log(path: Path) -> DecodedLog:
    """Decode a BLF / ASC / python-can .log file; a ConfigError for one that is not."""
    codec = Codec()
    rx = RxCounters()
    sets: list[dict[str, float]] = []
    row_of: dict[int, int] = {}  # the newest set sent with each counter
    frames = dict.fromkeys((*SENSOR_MESSAGES, COMMAND, "bad", "unknown"), 0)
    excess = 0
    messages, torn = _read_frames(path)
    for msg in messages:
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        before = rx.unknown_id
        rx.last_counter.clear()  # alive counters are the link's business, not the log's
        checked = codec.check(msg, rx)
        if checked is None:
            frames["unknown" if rx.unknown_id > before else "bad"] += 1
            continue
        name, values = checked
        frames[name] += 1
        counter = int(msg.data[6]) >> 4
        if name in SENSOR_MESSAGES:
            if not sets or row_of.get(counter) != len(sets) - 1:
                row_of[counter] = len(sets)
                sets.append({"t_wall": msg.timestamp})
            sets[-1].update(_channels(values))
            continue
        row = row_of.get(int(values["SensorCounter"]))
        if row is None:
            continue
        if "mode" in sets[row]:
            # the ECU's safe mode repeats its command while no set comes: not excess
            excess += int(values["Fault"]) != Fault.SENSOR_FRAMES_TIMEOUT
            continue
        sets[row].update(_channels(values), answer_ms=(msg.timestamp - sets[row]["t_wall"]) * 1e3)
    if not sets:
        raise ConfigError(f"{path}: no sensor frames of this simulator's bus in it")
    keys = sorted({k for s in sets for k in s} | {"answer_ms", "mode", "fault", "pump_h_cmd"})
    columns = {k: np.array([s.get(k, math.nan) for s in sets], dtype=np.float64) for k in keys}
    columns["t_s"] = columns.pop("t_wall") - sets[0]["t_wall"]
    return DecodedLog(columns, frames, excess, torn)


def _read_frames(path: Path) -> tuple[list[can.Message], str]:
    """The frames up to the end, or up to where a torn file (a killed run) stops making
    sense, and what stopped it ('' when the file ended cleanly)."""
    messages: list[can.Message] = []
    try:
        for msg in can.LogReader(str(path)):
            messages.append(msg)
    except Exception as exc:  # python-can's readers raise many kinds for a damaged file
        problem = f"{type(exc).__name__}: {exc}".strip()
        if not messages:
            raise ConfigError(f"{path}: not a readable bus log ({problem})") from None
        return messages, problem
    return messages, ""


def _channels(values: dict[str, float]) -> dict[str, float]:
    return {CHANNEL_OF[k]: float(v) for k, v in values.items() if k in CHANNEL_OF}
