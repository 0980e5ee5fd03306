"""The two ends of the bus: the simulator's link to an ECU, and the software ECU.

Both poll their bus on their own thread (``recv`` with a timeout); there is no
``can.Notifier`` thread competing with the loop for the GIL.

``CanLink`` (the simulator side; a ``CommandSource`` for the Session / ClosedLoop): each tick
it sends the three sensor frames, then either waits for the ECU's answer (lock-step, with a
timeout) or takes the latest valid command that has arrived (free-running). Without a valid
command for ``timeout_cycles`` ticks it returns the swashplate to zero and reports it.

``EcuNode`` (the software ECU): collects the three sensor frames of one counter value, runs
the controller on them and answers with one ``ECU_Command``. Without a complete, valid set
for ``timeout_cycles`` periods it enters its safe mode (trn_emergency, sensor_frames_timeout,
h = 0), and leaves it only when sensor sets are back and the steering wheel is in neutral.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can

from hstv_hil.canbus.codec import COMMAND, DRIVER, GYRO, WHEELS, Codec, RxCounters
from hstv_hil.canbus.inject import Injector, InjectRule
from hstv_hil.signals import Command, CommandSource, Fault, Measurements, Mode

TICK_S = 0.01
FRAME_BITS = 128  # an extended 8-byte frame with stuffing, for the bus-load estimate


@dataclass
class LinkStats:
    ticks: int = 0  # 10 ms cycles served (for the bus load)
    sent: int = 0
    received: int = 0
    late: int = 0  # commands that came after the plant had to go on without them
    missing: int = 0  # ticks without a fresh valid command
    timeouts: int = 0  # times the command timeout (swashplate to zero) began
    rx: RxCounters = field(default_factory=RxCounters)

    def bus_load_pct(self, bitrate: int) -> float:
        """Bus load of this node's traffic at the 10 ms cycle (simulated time, so lock-step
        runs faster than real time report the load the same traffic has in real time)."""
        seconds = max(self.ticks, 1) * TICK_S
        return 100.0 * (self.sent + self.received) * FRAME_BITS / (bitrate * seconds)

    def summary(self, bitrate: int) -> dict[str, float | int]:
        rx = self.rx
        return {
            "frames_sent": self.sent,
            "frames_received": self.received,
            "valid_received": rx.valid,
            "late": self.late,
            "missing": self.missing,
            "timeouts": self.timeouts,
            "counter_jumps": rx.counter_jump,
            "counter_repeats": rx.counter_repeat,
            "checksum_errors": rx.wrong_checksum,
            "length_errors": rx.wrong_length,
            "unknown_ids": rx.unknown_id,
            "bus_load_pct": round(self.bus_load_pct(bitrate), 2),
        }


class CanLink:
    """The simulator's end: Measurements out as frames, Command back."""

    def __init__(
        self,
        bus: can.BusABC,
        *,
        lockstep: bool = True,
        reply_timeout_s: float = 1.0,
        timeout_cycles: int = 3,
        inject: Sequence[InjectRule] = (),
        codec: Codec | None = None,
        on_event: Callable[[str, str], None] | None = None,
        log: can.Listener | None = None,
    ) -> None:
        self.bus = bus
        self.log = log
        self.codec = codec or Codec()
        self.lockstep = lockstep
        self.reply_timeout_s = reply_timeout_s
        self.timeout_cycles = timeout_cycles
        self.injector = Injector(inject, {m.frame_id: m.name for m in self.codec.db.messages})
        self.on_event = on_event
        self.stats = LinkStats()
        self.reset()

    def reset(self) -> None:
        self._counter = 0
        self._tick = 0
        self._last = Command()
        self._since_valid = 0
        self.timed_out = False

    def _event(self, kind: str, message: str) -> None:
        if self.on_event is not None:
            self.on_event(kind, message)

    def step(self, m: Measurements, t: float) -> Command:
        inj = self.injector
        if self.lockstep:
            self.stats.late += len(self._poll(0.0))  # answers to earlier ticks, too late
            fresh: list[Command] = []
        else:
            fresh = [cmd for cmd, _ in self._poll(0.0)]
        m = inj.sensors(m, t)
        sent = self._counter
        frames = self.codec.encode_measurements(m, sent)
        for frame in inj.frames(frames, t, self._tick, outgoing=True):
            self._send(frame)
        self._counter = (self._counter + 1) & 0xF
        if self.lockstep:
            # Once timed out, wait only a tick: a silent bus must not cost a second a tick.
            wait = TICK_S if self.timed_out else self.reply_timeout_s
            fresh = self._wait_reply(sent, time.monotonic() + wait)
        self._tick += 1
        self.stats.ticks += 1
        if fresh:
            self.stats.late += len(fresh) - 1
            self._last = fresh[-1]
            self._since_valid = 0
            if self.timed_out:
                self.timed_out = False
                self._event("link", "ECU commands are back")
            return self._last
        self.stats.missing += 1
        self._since_valid += 1
        if self._since_valid >= self.timeout_cycles:
            if not self.timed_out:
                self.timed_out = True
                self.stats.timeouts += 1
                self._event(
                    "link", f"no valid ECU command for {self._since_valid} ticks: swashplate to 0"
                )
            return Command(mode=self._last.mode, fault=self._last.fault)
        return self._last

    def _send(self, frame: can.Message) -> None:
        try:
            self.bus.send(frame)
            self.stats.sent += 1
            if self.log is not None:
                frame.timestamp = time.time()
                self.log.on_message_received(frame)
        except can.CanError as exc:  # a full queue or a bus-off: counted as not sent
            self._event("link", f"send failed: {exc}")

    def _accept(self, frame: can.Message) -> tuple[Command, int] | None:
        self.stats.received += 1
        checked = self.codec.check(frame, self.stats.rx)
        if checked is None or checked[0] != COMMAND:
            return None
        values = checked[1]
        return self.codec.command(values), int(values["SensorCounter"])

    def _poll(self, timeout: float) -> list[tuple[Command, int]]:
        frames = []
        while (frame := self.bus.recv(timeout)) is not None:
            frames.append(frame)
            if self.log is not None:
                self.log.on_message_received(frame)
            timeout = 0.0
        out = []
        for frame in self.injector.frames(frames, self._tick * TICK_S, self._tick, outgoing=False):
            accepted = self._accept(frame)
            if accepted is not None:
                out.append(accepted)
        return out

    def _wait_reply(self, sent_counter: int, deadline: float) -> list[Command]:
        """Lock-step: the command computed from the set just sent (its SensorCounter);
        any other command that arrives meanwhile is stale and counted late."""
        while True:
            remaining = deadline - time.monotonic()
            got = self._poll(max(remaining, 0.0))
            for cmd, answered in got:
                if answered == sent_counter:
                    return [cmd]
                self.stats.late += 1
            if remaining <= 0:
                return []


class EcuNode:
    """The software ECU: a controller behind the DBC's frames. ``wheel_turned`` tells the
    safe mode when the steering wheel is out of neutral (the controller's dead zone)."""

    def __init__(
        self,
        bus: can.BusABC,
        controller: CommandSource,
        wheel_turned: Callable[[float], bool],
        *,
        timeout_cycles: int | None = 3,
        codec: Codec | None = None,
    ) -> None:
        self.bus = bus
        self.controller = controller
        self.wheel_turned = wheel_turned
        self.codec = codec or Codec()
        self.timeout_cycles = timeout_cycles
        self.stats = LinkStats()
        self._stop = threading.Event()
        self.reset()

    def reset(self) -> None:
        self.controller.reset()
        self._counter = 0
        self._ticks = 0
        self._pending: dict[str, tuple[int, dict[str, float]]] = {}
        self._set_counter = 0
        self._last_set: float | None = None  # the timeout is armed by the first set
        self._next_safe = 0.0
        self.safe_mode = False

    def run(self) -> None:
        """Serve until ``stop()`` (on the calling thread)."""
        while not self._stop.is_set():
            self.poll(0.005)

    def stop(self) -> None:
        self._stop.set()

    def poll(self, timeout: float) -> None:
        frame = self.bus.recv(timeout)
        now = time.monotonic()
        if frame is not None:
            self.stats.received += 1
            checked = self.codec.check(frame, self.stats.rx)
            if checked is not None and checked[0] in (DRIVER, WHEELS, GYRO):
                counter = frame.data[6] >> 4
                self._pending[checked[0]] = (counter, checked[1])
                self._try_set(now)
        cycles = self.timeout_cycles
        last = self._last_set
        silent = cycles is not None and last is not None and now - last > cycles * TICK_S
        if silent and now >= self._next_safe:
            self._enter_safe()
            self._next_safe = now + TICK_S

    def _try_set(self, now: float) -> None:
        parts = [self._pending.get(name) for name in (DRIVER, WHEELS, GYRO)]
        if any(p is None for p in parts) or len({p[0] for p in parts if p}) != 1:
            return
        driver, wheels, gyro = (p[1] for p in parts if p)
        self._set_counter = parts[1][0] if parts[1] else 0
        self._pending.clear()
        self._last_set = now
        m = self.codec.measurements(driver, wheels, gyro)
        if self.safe_mode:
            if self.wheel_turned(m.steering_angle_deg):
                self._send(self._safe_command())
                return
            self.safe_mode = False
            self.controller.reset()
        self._send(self.controller.step(m, self._ticks * TICK_S))
        self._ticks += 1
        self.stats.ticks += 1

    def _safe_command(self) -> Command:
        return Command(mode=Mode.TRN_EMERGENCY, fault=Fault.SENSOR_FRAMES_TIMEOUT)

    def _enter_safe(self) -> None:
        self.safe_mode = True
        self.stats.ticks += 1
        self._send(self._safe_command())

    def _send(self, command: Command) -> None:
        try:
            frame = self.codec.encode_command(command, self._counter, self._set_counter)
            self.bus.send(frame)
            self.stats.sent += 1
        except can.CanError:
            pass  # counted by the other side as missing
        self._counter = (self._counter + 1) & 0xF


def start_ecu_thread(node: EcuNode) -> threading.Thread:
    thread = threading.Thread(target=node.run, name="hstv-ecu", daemon=True)
    thread.start()
    return thread
