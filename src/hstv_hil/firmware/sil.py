"""The C controller in the loop: ``SilController`` (a ``CommandSource`` calling the compiled
core with Measurements) and ``SilEcuNode`` (the compiled ECU task on a CAN bus, frames in and
out)."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from typing import Any

import can

from hstv_hil.canbus.codec import TICK_S
from hstv_hil.canbus.nodes import EcuStats, transmit
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.firmware import a2l, build
from hstv_hil.firmware.cconfig import calibration_fields, config_fields
from hstv_hil.signals import Command, Fault, Measurements, Mode, gear_code

_MODES = {int(m): m for m in Mode}
_FAULTS = {int(f): f for f in Fault}


def _fill(struct: Any, fields: dict[str, Any]) -> None:
    for name, value in fields.items():
        if isinstance(value, list):
            for i, v in enumerate(value):
                getattr(struct, name)[i] = v
        else:
            setattr(struct, name, value)


class _Compiled:
    """The library, and the two configuration structs filled from the dataclasses."""

    def __init__(self, config: ControllerConfig, calibration: Calibration) -> None:
        module = build.load()
        self.ffi, self.lib = module.ffi, module.lib
        self.c_calibration = self.ffi.new("hstv_calibration_t *")
        self.c_config = self.ffi.new("hstv_config_t *")
        _fill(self.c_calibration, calibration_fields(calibration))
        _fill(self.c_config, config_fields(config))


class SilController(_Compiled):
    """The C core behind the Python controller's interface: same config, same calibration,
    same Measurements in, Command out (the time is the core's own tick count, as on the
    ECU: the caller's ``t`` is not passed down)."""

    def __init__(self, config: ControllerConfig, calibration: Calibration) -> None:
        super().__init__(config, calibration)
        self.config, self.cal = config, calibration
        self._state = self.ffi.new("hstv_controller_t *")
        self._m = self.ffi.new("hstv_measurements_t *")
        self.reset()

    def reset(self) -> None:
        self.lib.hstv_controller_init(self._state, self.c_calibration, self.c_config)

    def flat_entry(self) -> tuple[int, int]:
        """The addresses of hstv_controller_step_flat and of this controller's state, for a
        compiled loop (``closedloop.run_compiled``); valid while this object lives."""
        ffi = self.ffi
        step = ffi.addressof(self.lib, "hstv_controller_step_flat")
        return int(ffi.cast("uintptr_t", step)), int(ffi.cast("uintptr_t", self._state))

    @staticmethod
    def gear_code(gear: str) -> int:
        return gear_code(gear)

    def step(self, m: Measurements, t: float) -> Command:
        c = self._m
        c.steering_angle_deg = m.steering_angle_deg
        c.turn_in_place = int(m.turn_in_place)
        c.gear = gear_code(m.gear)
        c.accelerator = m.accelerator
        c.wheel_left_rad_s = m.wheel_left_rad_s
        c.wheel_right_rad_s = m.wheel_right_rad_s
        c.engine_rad_s = m.engine_rad_s
        c.yaw_rate_rad_s = m.yaw_rate_rad_s
        c.sensor_ok = int(m.sensor_ok)
        out = self.lib.hstv_controller_step(self._state, c)
        return Command(
            pump_h=out.pump_h,
            gearbox_brake=bool(out.gearbox_brake),
            mode=_MODES[out.mode],
            fault=_FAULTS[out.fault],
            curvature_req_1_m=out.curvature_req_1_m,
        )


class SilEcuNode(_Compiled):
    """The C ECU image (hstv_xcp.c: the ECU task with its C codec, checks, safe mode and core,
    and the XCP slave) behind a python-can bus: Python only moves bytes between the bus and
    the library. The same ``run`` / ``poll`` / ``stop`` / ``stats`` / ``clock_tick`` as
    ``EcuNode`` (the 10 ms task runs on the wall clock, or once per ``clock_tick()`` with
    ``simulated_clock``). XCP answers at the addresses of the library's hstv.a2l
    (``firmware.a2l``): every node maps that image onto its own."""

    def __init__(
        self,
        bus: can.BusABC,
        config: ControllerConfig,
        calibration: Calibration,
        *,
        timeout: bool = True,
        simulated_clock: bool = False,
    ) -> None:
        super().__init__(config, calibration)
        self.bus = bus
        self.timeout = timeout
        self.simulated_clock = simulated_clock
        self._lock = threading.Lock()  # poll (the ECU's thread) against clock_tick (the loop's)
        self._ecu = self.ffi.new("hstv_ecu_t *")
        self._out = self.ffi.new(f"hstv_can_frame_t[{self.lib.HSTV_ECU_MAX_OUT}]")
        self._base = a2l.image_base(a2l.sil_library(), self.ffi.sizeof("hstv_ecu_t"))
        self._xcp_ids = (self.lib.HSTV_XCP_CMD_ID, self.lib.HSTV_XCP_RES_ID)  # not sensor frames
        self._stop = threading.Event()
        self.stats = EcuStats()
        self.reset()

    def reset(self) -> None:
        self.lib.hstv_ecu_init(self._ecu, self.c_calibration, self.c_config, self._base)
        self._next_period = time.monotonic() + TICK_S

    @property
    def safe_mode(self) -> bool:
        return bool(self._ecu.task.safe_mode)

    @contextlib.contextmanager
    def held(self) -> Iterator[Any]:
        """The ECU image (``hstv_ecu_t *``) to call directly while the node's thread waits
        (benchmarks: the slave configured over the bus, then timed in C)."""
        with self._lock:
            yield self._ecu

    def run(self) -> None:
        while not self._stop.is_set():
            self.poll(0.005)

    def stop(self) -> None:
        self._stop.set()

    def poll(self, timeout: float) -> None:
        frame = self.bus.recv(timeout)
        with self._lock:
            if frame is not None:
                xcp = not frame.is_extended_id and frame.arbitration_id in self._xcp_ids
                if xcp:
                    self.stats.xcp.count(frame)
                else:
                    self.stats.received += 1
                data = bytes(frame.data)
                n = self.lib.hstv_ecu_rx(
                    self._ecu, frame.arbitration_id, data, len(data), self._out
                )
                if self._send(n) and not xcp:
                    self.stats.sets += 1
            now = time.monotonic()
            if not self.simulated_clock and now >= self._next_period:  # the ECU's own period
                self._next_period = max(self._next_period + TICK_S, now)
                self._period()

    def handled(self) -> int:
        """Sensor frames received and dealt with, their answers sent (under the poll's lock)."""
        with self._lock:
            return self.stats.received

    def clock_tick(self) -> None:
        """One 10 ms period of the simulated clock (``simulated_clock``)."""
        with self._lock:
            self._period()

    def _period(self) -> None:
        if self.timeout:
            was_safe = self.safe_mode
            sent = self.lib.hstv_ecu_10ms(self._ecu, self._out)
            self.stats.safe_mode_entries += self.safe_mode and not was_safe
            self._send(sent)

    def _send(self, n: int) -> int:
        """Send the library's n frames; how many were commands."""
        commands = 0
        for i in range(n):
            f = self._out[i]
            data = bytes(self.ffi.buffer(f.data, f.len))
            xcp = f.id == self.lib.HSTV_XCP_RES_ID
            frame = can.Message(arbitration_id=f.id, data=data, is_extended_id=not xcp)
            if xcp:
                self.stats.xcp.count(frame)
                transmit(self.bus, frame, None)
            else:
                transmit(self.bus, frame, self.stats)
                commands += 1
        return commands
