"""The telemetry of one tick (one float64 row) and the ring the loop writes it to.

The loop thread writes one row per tick into a preallocated ring; readers (the GUI, the
recorder, the CLI) pull copies with ``read_since(seq)``. A lock held for the row write and for
each copy makes every row a reader sees whole (no torn records); it is held for microseconds.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hstv_hil.record import ChannelSpec

FloatArray = npt.NDArray[np.float64]

CHANNELS: tuple[ChannelSpec, ...] = (
    ChannelSpec("t_s", "s", "simulated time since the last reset"),
    ChannelSpec("seq", "", "tick sequence number since the session started (1, 2, ...)"),
    ChannelSpec("tick", "", "tick number since the last reset (0, 1, ...)"),
    ChannelSpec("vx_m_s", "m/s", "longitudinal speed, body frame"),
    ChannelSpec("vy_m_s", "m/s", "lateral speed, body frame, + = left"),
    ChannelSpec("yaw_rate_rad_s", "rad/s", "yaw rate, + = left"),
    ChannelSpec("x_m", "m", "position, fixed frame"),
    ChannelSpec("y_m", "m", "position, fixed frame"),
    ChannelSpec("heading_rad", "rad", "heading, fixed frame"),
    ChannelSpec("speed_m_s", "m/s", "speed of the centre of mass"),
    ChannelSpec("ax_m_s2", "m/s^2", "longitudinal acceleration"),
    ChannelSpec("ay_m_s2", "m/s^2", "lateral acceleration"),
    ChannelSpec("engine_rad_s", "rad/s", "engine speed"),
    ChannelSpec("motor_rad_s", "rad/s", "HSSM motor speed"),
    ChannelSpec("drive_wheel_left_rad_s", "rad/s", "left drive wheel (side 1)"),
    ChannelSpec("drive_wheel_right_rad_s", "rad/s", "right drive wheel (side 2)"),
    ChannelSpec("pressure_pr_pa", "Pa", "HSSM pressure line"),
    ChannelSpec("pressure_ret_pa", "Pa", "HSSM return line"),
    ChannelSpec("swashplate", "", "pump displacement fraction e_p"),
    ChannelSpec("curvature_actual_1_m", "1/m", "the path's: yaw rate / |v|, signed by v_x"),
    ChannelSpec("curvature_theoretical_1_m", "1/m", "Eq. 1 from the drive-wheel speeds"),
    ChannelSpec("steering_angle_deg", "deg", "driver: steering-wheel angle, + = left"),
    ChannelSpec("accelerator", "", "driver: accelerator pedal 0..1"),
    ChannelSpec("brake", "", "driver: service brake 0..1"),
    ChannelSpec("gear", "", "driver: gear, R = -1, N = 0, 1..n"),
    ChannelSpec("turn_in_place", "", "driver: turn-in-place button (1 = held)"),
    ChannelSpec("pump_h_cmd", "", "applied to the plant: pump command h"),
    ChannelSpec("gearbox_brake_cmd", "", "applied to the plant: gearbox brake request"),
    ChannelSpec("mode", "", "as received: 0 straight, 1 trn_default, 2 trn_b2, 3 trn_emergency"),
    ChannelSpec("fault", "", "as received: fault code (hstv_hil.signals.Fault), 0 = none"),
    ChannelSpec("link_ok", "", "1: the applied command is fresh; 0: a fallback or none"),
    ChannelSpec(
        "command_age_ticks", "ticks", "ticks since the sensor set the command answers (nan: none)"
    ),
    ChannelSpec("command_source", "", "0 in-process, 1 ecu, 2 fallback (stale held or h = 0)"),
    ChannelSpec("curvature_req_1_m", "1/m", "controller: required curvature k_req"),
    ChannelSpec("curvature_est_1_m", "1/m", "controller: estimated actual curvature"),
    ChannelSpec("correction", "", "controller: curvature-feedback correction"),
    ChannelSpec("dw_req_rad_s", "rad/s", "controller: required drive-wheel speed difference"),
    ChannelSpec("dw_meas_rad_s", "rad/s", "controller: measured drive-wheel speed difference"),
    ChannelSpec("lateness_us", "us", "wall clock: how late this tick started (0 in lock-step)"),
    ChannelSpec("tick_us", "us", "wall clock: compute time of this tick"),
)
COLUMN = {c.name: i for i, c in enumerate(CHANNELS)}
N_COLUMNS = len(CHANNELS)
#: Channels that measure the wall clock: the only ones two identical runs may differ in.
WALL_CLOCK_CHANNELS = ("lateness_us", "tick_us")


def gear_code(gear: str) -> float:
    return -1.0 if gear == "R" else 0.0 if gear == "N" else float(gear)


@dataclass(frozen=True)
class TelemetryBatch:
    """Rows with sequence numbers first_seq .. last_seq (copies; empty if nothing new)."""

    rows: FloatArray  # (n, N_COLUMNS)
    last_seq: int
    lost: int  # rows overwritten in the ring before this reader got them

    def column(self, name: str) -> FloatArray:
        return self.rows[:, COLUMN[name]]

    def __len__(self) -> int:
        return int(self.rows.shape[0])


class TelemetryRing:
    def __init__(self, capacity: int) -> None:
        if capacity < 2:
            raise ValueError("capacity must be >= 2 rows")
        self.capacity = capacity
        self._rows = np.zeros((capacity, N_COLUMNS))
        self._seq = 0  # rows written so far; row k (1-based) lives at (k - 1) % capacity
        self._lock = threading.Lock()

    @property
    def seq(self) -> int:
        return self._seq

    def write(self, row: FloatArray) -> int:
        with self._lock:
            self._rows[self._seq % self.capacity] = row
            self._seq += 1
            return self._seq

    def read_since(self, seq: int, limit: int | None = None) -> TelemetryBatch:
        """Copies of the rows after ``seq`` (at most ``limit``, oldest first)."""
        with self._lock:
            last = self._seq
            first = max(seq, last - self.capacity)
            if limit is not None:
                last = min(last, first + limit)
            idx = np.arange(first, last) % self.capacity
            rows = self._rows[idx]  # fancy indexing copies
        return TelemetryBatch(rows=rows, last_seq=last, lost=first - seq)
