"""The controller's interface: what it measures and what it commands.

These two small frozen dataclasses are the whole contract between the plant side and the
controller, whether the controller runs in-process or behind CAN frames (the CAN layer maps
DBC signals onto exactly these fields). Nothing here imports the model, the controller or CAN.

Sign conventions: the steering-wheel angle is positive turned to the left (counter-clockwise
seen by the driver). Curvature is the path's, yaw rate / |v| signed by the direction of travel
v_x (``model.plant.actual_curvature``; the sign Eq. 1 gives):
positive = left forwards, and backwards too, as in a car (reversing with the wheel to the left,
the nose swings right and the tail goes to the driver's left). Side 1 / "left" is the left
track. Positive pump command h turns the right track faster than the left.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import Protocol


class _Labelled(IntEnum):
    @property
    def label(self) -> str:
        """The lower-case name the paper and the DBC use (e.g. 'trn_b2')."""
        return self.name.lower()


class Mode(_Labelled):
    """The four states of the paper's state machine (Fig. 8)."""

    STRAIGHT = 0
    TRN_DEFAULT = 1
    TRN_B2 = 2
    TRN_EMERGENCY = 3


class Fault(_Labelled):
    """Why the controller is in trn_emergency (0 = none)."""

    NONE = 0
    WHEEL_LEFT_MISSING = 1
    WHEEL_RIGHT_MISSING = 2
    WHEEL_LEFT_OUT_OF_RANGE = 3
    WHEEL_RIGHT_OUT_OF_RANGE = 4
    WHEEL_LEFT_STUCK = 5
    WHEEL_RIGHT_STUCK = 6
    WHEEL_SPEEDS_IMPLAUSIBLE = 7
    ENGINE_MISSING = 8
    ENGINE_OUT_OF_RANGE = 9
    SENSOR_FRAMES_TIMEOUT = 10  # CAN: no complete, valid sensor set for 3 cycles
    GEAR_UNKNOWN = 11  # a gear the calibration does not have (calibrated for another vehicle)

    @classmethod
    def from_code(cls, code: int) -> Fault | None:
        """The fault with this code, or None for a code this version does not know."""
        return cls(code) if code in cls._value2member_map_ else None


def gear_code(gear: str) -> int:
    """The gear's number as the ECU takes it (-1 R, 0 N, 1..n); a name the controller would
    not know ('0', '9', 'x') is 99, which no calibration has either."""
    if gear in ("R", "N"):
        return -1 if gear == "R" else 0
    return int(gear) if gear.isdigit() and gear[0] != "0" else 99


class SensorOk(IntFlag):
    """Validity bits of the sensor signals (set = present and valid at the source)."""

    NONE = 0
    WHEEL_LEFT = 1
    WHEEL_RIGHT = 2
    ENGINE = 4
    GYRO = 8  # an optional yaw-rate gyro is fitted and its signal is valid


SENSORS_WITHOUT_GYRO = SensorOk.WHEEL_LEFT | SensorOk.WHEEL_RIGHT | SensorOk.ENGINE
ALL_SENSORS = SENSORS_WITHOUT_GYRO | SensorOk.GYRO


@dataclass(frozen=True, slots=True)
class Measurements:
    """One 10 ms sample of everything the controller reads."""

    steering_angle_deg: float = 0.0  # positive = turned left
    turn_in_place: bool = False  # the turn-in-place button is held
    gear: str = "N"  # 'R', 'N', '1'..'n'
    accelerator: float = 0.0  # 0..1
    wheel_left_rad_s: float = 0.0  # drive-wheel (sprocket) speeds, positive forwards
    wheel_right_rad_s: float = 0.0
    engine_rad_s: float = 0.0
    yaw_rate_rad_s: float = 0.0  # only meaningful with SensorOk.GYRO; positive = to the left
    sensor_ok: int = SENSORS_WITHOUT_GYRO


@dataclass(frozen=True, slots=True)
class Command:
    """One 10 ms output of the controller."""

    pump_h: float = 0.0  # swashplate command in [-1, 1]
    gearbox_brake: bool = False  # brake the gearbox output shaft (turn in place)
    mode: Mode = Mode.STRAIGHT
    fault: Fault = Fault.NONE
    # What the steering angle asks for (0 in trn_b2 and trn_emergency, where no curvature is
    # defined); carried so that a display can show it whichever controller runs.
    curvature_req_1_m: float = 0.0


class CommandOrigin(_Labelled):
    """Where the command applied in a tick came from (the record's ``command_source``)."""

    IN_PROCESS = 0  # the controller called directly
    ECU = 1  # a fresh ECU_Command (younger than the stale limit)
    FALLBACK = 2  # the link's fallback: a stale command held, or the swashplate to zero


@dataclass(frozen=True)
class LinkState:
    """How the command applied in a tick reached the plant (recorded every tick)."""

    ok: bool = True  # a fresh command: not stale, not a fallback, not missing
    age_ticks: float = 0.0  # ticks since the sensor set it answers was sent (nan: none yet)
    origin: CommandOrigin = CommandOrigin.IN_PROCESS


IN_PROCESS_LINK = LinkState()


class CommandSource(Protocol):
    """What closes the loop: the in-process controller, a CAN link to an ECU, or (on the ECU's
    side of the bus) the controller the software ECU runs."""

    def reset(self) -> None: ...
    def step(self, m: Measurements, t: float) -> Command: ...
