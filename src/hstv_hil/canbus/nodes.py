"""The two ends of the bus: the simulator's link to an ECU, and the software ECU.

Both poll their bus on their own thread (``recv`` with a timeout); there is no
``can.Notifier`` thread competing with the loop for the GIL.

``CanLink`` (the simulator side; a ``CommandSource`` for the Session / ClosedLoop): each tick
it takes the commands that arrived, sends the three sensor frames, and in lock-step waits for
the answer to that set. Every command is paired with the set it answers (its SensorCounter);
its age (ticks since that set) decides: fresh (applied), stale (``LinkPolicy``: held, then the
swashplate to zero), and repeats or stragglers are counted. ``link_state`` says how the
applied command came about, for the record.

``EcuNode`` (the software ECU): collects the three sensor frames of one counter value, runs
the controller on them and answers with one ``ECU_Command``. Without a complete, valid set
for ``timeout_cycles`` periods it enters its safe mode (trn_emergency, sensor_frames_timeout,
h = 0), and leaves it only when sensor sets are back and the steering wheel is in neutral.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import can

from hstv_hil.canbus.codec import (
    COMMAND,
    DRIVER,
    GYRO,
    TICK_S,
    WHEELS,
    XCP_IDS,
    Codec,
    RxCounters,
    bus_load_pct,
)
from hstv_hil.canbus.inject import Injector, InjectRule
from hstv_hil.canbus.linkstats import ECU_TIMEOUT_CYCLES, LinkPolicy, LinkStats
from hstv_hil.signals import (
    Command,
    CommandOrigin,
    CommandSource,
    Fault,
    LinkState,
    Measurements,
    Mode,
)

UNPAIRED_TICKS = 3  # lock-step: ticks of answers that echo no set sent before it is named


#: Lock-step with a software ECU: how often a wait asks whether it has handled every frame.
HANDLED_POLL_S = 0.001


class CanLink:
    """The simulator's end: Measurements out as frames, Command back, judged by its age."""

    def __init__(
        self,
        bus: can.BusABC,
        *,
        lockstep: bool = True,
        policy: LinkPolicy | None = None,
        inject: Sequence[InjectRule] = (),
        codec: Codec | None = None,
        on_event: Callable[[str, str], None] | None = None,
        log: can.Listener | None = None,
        ecu_clock: Callable[[], None] | None = None,
        ecu_handled: Callable[[], int] | None = None,
    ) -> None:
        self.bus = bus
        self.log = log
        self.ecu_clock = ecu_clock  # lock-step with a software ECU: its period, once a tick
        # ... and how many frames it has handled (answers sent): once it has every frame sent,
        # a tick need not wait on for an answer it will not give (a set a fault broke)
        self.ecu_handled = ecu_handled
        self.codec = codec or Codec()
        self.lockstep = lockstep
        self.policy = policy or LinkPolicy()
        self.injector = Injector(inject, {m.frame_id: m.name for m in self.codec.db.messages})
        self.on_event = on_event
        self.stats = LinkStats()
        self.best_age = 0 if lockstep else 1
        self.answer_wait_s = self.policy.answer_wait_s(simulated_ecu_clock=ecu_clock is not None)
        self.reset()

    def reset(self) -> None:
        self._tick = 0
        self._sent_tick = -1  # the tick of the last sensor set sent
        self._newest: tuple[Command, int] | None = None  # a command and the tick it answers
        self._received = Command()  # the last valid command to arrive
        self._answered = True  # the last tick's own set was answered (lock-step waits long)
        self._on_bus = -1  # the tick of the newest answer seen on the bus, as it came
        self._bus_rx = RxCounters()  # the bus as it came, before any injected fault
        self._heard = True  # the last set's answer reached the bus (the ECU is there)
        # The last set went out as encoded: an injected fault that broke it leaves _heard as
        # it was (the ECU's silence after it says nothing of the ECU).
        self._set_intact = False
        self._sent_at = [0.0] * 16  # when each of the last 16 sets went out (by counter)
        self._timed = -1  # the newest set whose answer latency is recorded
        self._echo_run = 0  # free-running: answers in a row that echoed the same counter
        self._by_arrival = False  # free-running: the ECU does not echo; paired as they come
        self._last_echo: int | None = None
        self._echo_tick = -1
        self._unpaired = 0
        self._named_unpaired = self._named_excess = False
        self._condition = "fresh"  # fresh, stale (held) or zero: events on each change
        self._since_fresh = 0
        self.link_state = LinkState(ok=False, age_ticks=math.nan, origin=CommandOrigin.FALLBACK)

    @property
    def received(self) -> Command:
        """The last valid command to arrive, whatever set it answered (its mode and fault)."""
        return self._received

    def _event(self, kind: str, message: str) -> None:
        if self.on_event is not None:
            self.on_event(kind, message)

    def step(self, m: Measurements, t: float) -> Command:
        tick = self._tick
        started = time.monotonic()  # the waits run from here: the tick keeps its period
        if self.ecu_clock is not None:
            self.ecu_clock()  # before the set: a timeout's safe command is seen this tick
        arrived = self._take(self._poll(0.0))  # what came since the last tick
        if self._set_intact:
            # The ECU is there when the last set's answer reached the bus by now, whether or
            # not within that tick's wait: an answer a little past the cutoff (late, counted
            # so) must not shorten the next wait and make every answer after it late.
            self._heard = self._on_bus >= tick - 1
        m = self.injector.sensors(m, t)
        frames = self.codec.encode_measurements(m, tick & 0xF)
        sent = list(self.injector.frames(frames, tick, outgoing=True))
        for frame in sent:
            self._send(frame)
        self._sent_at[tick & 0xF] = time.monotonic()
        self._sent_tick = tick
        self._set_intact = _unchanged(sent, frames)
        if self.lockstep:
            # While the ECU is silent, wait half a tick only: a silent ECU must not stall
            # simulated time, and the answer of an ECU that is back is seen at once. An
            # answer that reached the bus ends the wait even where an injected fault then
            # drops or holds it: the wait is for the ECU, not for the fault. Likewise a set
            # an injected fault broke says nothing of the ECU: its silence leaves the next
            # whole set's wait as it was (a busy host's ECU thread took over the half tick).
            wait = self.answer_wait_s if self._heard else min(self.answer_wait_s, 0.5 * TICK_S)
            arrived += self._wait_answer(tick, started + wait)
            self._answered = self._newest is not None and self._newest[1] == tick
            self.stats.unanswered_ticks += not self._answered
            self._check_pairing(arrived)
        self._tick += 1
        return self._apply(tick)

    def _set_tick(self, echo: int) -> int:
        """The tick whose sensor set carried counter ``echo`` (the latest such, 16 ticks)."""
        return self._sent_tick - ((self._sent_tick - echo) & 0xF)

    def _take(self, answers: list[tuple[Command, int]]) -> int:
        """Keep the answer to the newest set; count repeats and stragglers."""
        for cmd, echo in answers:
            self._received = cmd  # mode and fault as received, whatever set it answers
            if self._sent_tick < 0:
                self.stats.late_commands += 1  # an answer before any set was sent: old
                continue
            answered = self._sent_tick if self._no_echo(echo) else self._set_tick(echo)
            newest = self._newest[1] if self._newest is not None else -1
            if answered < 0:
                self.stats.late_commands += 1  # a set from before this run (a reset)
            elif answered == newest:
                # The safe mode's repeats while no set arrives are the ECU's documented
                # behaviour (EcuNode): received, not excess.
                if cmd.fault is not Fault.SENSOR_FRAMES_TIMEOUT:
                    self.stats.excess_commands += 1
                if not self._named_excess and self.stats.excess_commands:
                    self._named_excess = True
                    self._event(
                        "link",
                        f"more than one ECU_Command for sensor set {echo}: the ECU must send one "
                        "per set (the first is applied; the rest counted as excess_commands)",
                    )
            elif answered < newest:
                self.stats.late_commands += 1
            else:
                self._newest = (cmd, answered)
                self.stats.commands += 1
        return len(answers)

    def _no_echo(self, echo: int) -> bool:
        """Free-running: an ECU whose SensorCounter stays put while the sets advance does not
        echo it; the DBC allows that free-running, so its commands are paired by arrival
        (each with the newest set sent before it), with a warning once."""
        if self.lockstep or self._by_arrival:
            return self._by_arrival
        same = echo == self._last_echo and self._sent_tick > self._echo_tick
        self._echo_run = self._echo_run + 1 if same else 0
        self._last_echo, self._echo_tick = echo, self._sent_tick
        if self._echo_run >= UNPAIRED_TICKS:
            self._by_arrival = True
            self._event(
                "link",
                f"warning: ECU_Command.SensorCounter stays at {echo} while the sets advance: "
                "the ECU does not echo it; its commands are paired by arrival (free-running "
                "only; ages are then 1 at best, and lateness is not seen)",
            )
        return self._by_arrival

    def _check_pairing(self, arrived: int) -> None:
        """Lock-step: commands that keep arriving but never answer the set just sent mean
        the ECU does not echo SensorCounter; say so once."""
        self._unpaired = self._unpaired + 1 if arrived and not self._answered else 0
        if self._unpaired >= UNPAIRED_TICKS and not self._named_unpaired:
            self._named_unpaired = True
            echo = self._newest[1] & 0xF if self._newest is not None else "none"
            self._event(
                "link",
                f"the ECU answers but ECU_Command.SensorCounter does not echo the set's counter "
                f"(sent {self._sent_tick & 0xF}, newest echo {echo}, {self._unpaired} ticks): "
                "lock-step cannot pair answers; the fallback applies (fix the echo, or run "
                "without --lockstep)",
            )

    def _apply(self, tick: int) -> Command:
        st, policy = self.stats, self.policy
        st.ticks += 1
        st.safe_mode_ticks += self._received.fault is Fault.SENSOR_FRAMES_TIMEOUT
        if self._newest is None:
            st.link_down_ticks += 1
            if st.ticks == self.policy.stale_ticks + self.best_age:
                self._event("link", f"no ECU_Command yet after {st.ticks} ticks: swashplate at 0")
            self.link_state = LinkState(False, math.nan, CommandOrigin.FALLBACK)
            return Command()
        cmd, answered = self._newest
        age = tick - answered
        st.max_age = max(st.max_age, age)
        st.late_ticks += age > self.best_age
        if age < policy.stale_ticks:
            self._change("fresh", age)
            self.link_state = LinkState(True, age, CommandOrigin.ECU)
            return cmd
        st.stale_ticks += 1
        self.link_state = LinkState(False, age, CommandOrigin.FALLBACK)
        if policy.fallback == "hold" and age < policy.zero_after_ticks:
            self._change("stale", age)
            got = self._received
            return replace(cmd, mode=got.mode, fault=got.fault)
        st.link_down_ticks += 1
        self._change("zero", age)
        got = self._received
        return Command(mode=got.mode, fault=got.fault, curvature_req_1_m=got.curvature_req_1_m)

    def _change(self, condition: str, age: int) -> None:
        previous, self._condition = self._condition, condition
        without = self._since_fresh
        self._since_fresh = 0 if condition == "fresh" else without + 1
        if condition == previous:
            return
        if condition == "fresh":
            self._event("link", f"ECU commands fresh again (after {without} ticks)")
        elif condition == "stale":
            self._event(
                "link",
                f"ECU command stale ({age} ticks old, limit {self.policy.stale_ticks}): held",
            )
        else:
            self.stats.fallbacks += 1
            p = self.policy
            self._event(
                "link",
                f"ECU command {age} ticks old (stale from {p.stale_ticks}, h = 0 from "
                f"{p.zero_after_ticks if p.fallback == 'hold' else p.stale_ticks}): swashplate "
                "to 0",
            )

    def _send(self, frame: can.Message) -> None:
        try:
            self.bus.send(frame)
            self.stats.sent += 1
            if self.log is not None:
                frame.timestamp = time.time()
                frame.is_rx = False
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
        frames, due = [], []
        while (frame := self.bus.recv(timeout)) is not None:
            frames.append(frame)
            due.append(self._tick)
            if self.log is not None:
                self.log.on_message_received(frame)
            heard = self.codec.check(frame, self._bus_rx)
            if heard is not None and heard[0] == COMMAND and self._sent_tick >= 0:
                self._on_bus = self._set_tick(int(heard[1]["SensorCounter"]))
                self._time_answer(self._on_bus)
                if not self._by_arrival:
                    due[-1] = self._on_bus + self.best_age
            timeout = 0.0
        out = []
        for frame in self.injector.frames(frames, self._tick, outgoing=False, due=due):
            accepted = self._accept(frame)
            if accepted is not None:
                out.append(accepted)
        return out

    def _time_answer(self, answered: int) -> None:
        """The latency of a set's first answer on the bus (before any injected fault)."""
        if answered > self._timed and answered >= 0:
            self._timed = answered
            latency = time.monotonic() - self._sent_at[answered & 0xF]
            self.stats.latencies_ms.append(1000.0 * latency)

    def _wait_answer(self, tick: int, deadline: float) -> int:
        """Lock-step: poll until the answer to this tick's set (its SensorCounter) is in, or
        has at least reached the bus (an injected fault may drop or hold it); the number of
        commands that arrived."""
        arrived = 0
        # a software ECU's progress is asked between short waits; a real one is only waited for
        slice_s = HANDLED_POLL_S if self.ecu_handled is not None else math.inf
        while True:
            remaining = deadline - time.monotonic()
            arrived += self._take(self._poll(min(max(remaining, 0.0), slice_s)))
            answered = self._newest is not None and self._newest[1] == tick
            if answered or self._on_bus == tick:
                return arrived
            if self.ecu_handled is not None and self.ecu_handled() >= self.stats.sent:
                return arrived + self._take(self._poll(0.0))  # all it sent is in by now
            if remaining <= 0:
                self.stats.answer_timeouts += 1
                return arrived


def _unchanged(sent: Sequence[can.Message], frames: Sequence[can.Message]) -> bool:
    """The sensor set went out as encoded (no injected fault dropped or altered a frame)."""
    return len(sent) == len(frames) and all(
        a.arbitration_id == b.arbitration_id and bytes(a.data) == bytes(b.data)
        for a, b in zip(sent, frames, strict=True)
    )


def standard_frame_bits(data_bytes: int) -> int:
    """An 11-bit frame's bits on the wire, worst-case stuffing (XCP's frames)."""
    return 47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) // 4


@dataclass
class XcpTraffic:
    frames: int = 0
    bits: int = 0

    def count(self, frame: can.Message) -> None:
        self.frames += 1
        self.bits += standard_frame_bits(len(frame.data))


@dataclass
class EcuStats:
    sets: int = 0  # complete sensor sets answered
    sent: int = 0
    received: int = 0
    safe_mode_entries: int = 0
    rx: RxCounters = field(default_factory=RxCounters)
    xcp: XcpTraffic = field(default_factory=XcpTraffic)  # XCP's frames, both ways

    def summary(self, bitrate: int) -> dict[str, float | int | None]:
        return {
            "sets": self.sets,
            "frames_sent": self.sent,
            "frames_received": self.received,
            "safe_mode_entries": self.safe_mode_entries,
            **self.rx.summary(),
            "bus_load_pct": round(bus_load_pct(self.sent + self.received, self.sets, bitrate), 2),
            "xcp_frames": self.xcp.frames,
            "xcp_bus_load_pct": round(
                100.0 * self.xcp.bits / (bitrate * max(self.sets, 1) * TICK_S), 2
            ),
        }


def transmit(bus: can.BusABC, frame: can.Message, stats: EcuStats | None) -> None:
    """Send an ECU's frame; a full queue or a bus-off is left to the simulator to count as a
    missing answer."""
    try:
        bus.send(frame)
        if stats is not None:
            stats.sent += 1
    except can.CanError:
        pass


class EcuLike(Protocol):
    """What a link needs of an ECU it runs: EcuNode (Python) or firmware.sil.SilEcuNode (C)."""

    bus: can.BusABC

    @property
    def safe_mode(self) -> bool: ...
    @property
    def stats(self) -> EcuStats: ...
    def run(self) -> None: ...
    def stop(self) -> None: ...
    def clock_tick(self) -> None: ...
    def handled(self) -> int: ...


class EcuNode:
    """The software ECU: a controller behind the DBC's frames. ``wheel_turned`` tells the
    safe mode when the steering wheel is out of neutral (the controller's dead zone).
    ``answer_delay_s`` holds each answer back that long, ``drop_every`` leaves out every
    n-th answer, ``answers_per_set`` sends each that many times: a slow, lossy or chattering
    ECU, to try the simulator's judgement on (``hstv-hil ecu --answer-delay-ms``,
    ``--drop-every``, ``--answers-per-set``).

    The sensor timeout counts the ECU's 10 ms periods: on the wall clock, or, with
    ``simulated_clock``, one period per ``clock_tick()`` (a lock-step simulator calls it once a
    tick, before it sends that tick's set): a busy host cannot fake a timeout, and a lost set
    times out after the same number of simulated ticks on every run."""

    def __init__(
        self,
        bus: can.BusABC,
        controller: CommandSource,
        wheel_turned: Callable[[float], bool],
        *,
        timeout_cycles: int | None = ECU_TIMEOUT_CYCLES,
        codec: Codec | None = None,
        answer_delay_s: float = 0.0,
        drop_every: int = 0,
        answers_per_set: int = 1,
        simulated_clock: bool = False,
    ) -> None:
        self.bus = bus
        self.simulated_clock = simulated_clock
        self._lock = threading.Lock()  # poll (the ECU's thread) against clock_tick (the loop's)
        self.controller = controller
        self.wheel_turned = wheel_turned
        self.codec = codec or Codec()
        self.timeout_cycles = timeout_cycles
        self.answer_delay_s = answer_delay_s
        self.drop_every = drop_every
        self.answers_per_set = answers_per_set
        self.stats = EcuStats()
        self._stop = threading.Event()
        self.reset()

    def reset(self) -> None:
        self.controller.reset()
        self._counter = 0
        self._ticks = 0
        self._pending: dict[str, tuple[int, dict[str, float]]] = {}
        self._set_counter = 0
        self._periods_silent = -1  # own periods since the last set (-1: unarmed)
        self._next_period = time.monotonic() + TICK_S
        self._outbox: collections.deque[tuple[float, can.Message]] = collections.deque()
        self.safe_mode = False

    def run(self) -> None:
        """Serve until ``stop()`` (on the calling thread)."""
        while not self._stop.is_set():
            self.poll(0.005)

    def stop(self) -> None:
        self._stop.set()

    def clock_tick(self) -> None:
        """One 10 ms period of the simulated clock (``simulated_clock``)."""
        with self._lock:
            self._period(time.monotonic())

    def handled(self) -> int:
        """Frames received and dealt with, their answers sent (read under the poll's lock)."""
        with self._lock:
            return self.stats.received

    def _period(self, now: float) -> None:
        """One of the ECU's own 10 ms periods: the sensor timeout counts these, as the C
        task's ``hstv_task_10ms`` does (safe mode on the 4th period without a set, 30-40 ms
        after the last one), never the wall time since the set (a set 30.5 ms late is not
        a timeout on a TTC 580 polling every 10 ms)."""
        if self._periods_silent < 0:
            return
        self._periods_silent = min(self._periods_silent + 1, 1 << 20)
        if self.timeout_cycles is not None and self._periods_silent > self.timeout_cycles:
            self._enter_safe_mode(now)

    def _enter_safe_mode(self, now: float) -> None:
        if not self.safe_mode:
            self.stats.safe_mode_entries += 1
        self.safe_mode = True
        self._send(self._safe_command(), now)

    def poll(self, timeout: float) -> None:
        if self._outbox:
            timeout = min(timeout, max(self._outbox[0][0] - time.monotonic(), 0.0))
        frame = self.bus.recv(timeout)
        with self._lock:
            self._handle(frame)

    def _handle(self, frame: can.Message | None) -> None:
        now = time.monotonic()
        if frame is not None:
            xcp = not frame.is_extended_id and frame.arbitration_id in XCP_IDS
            if xcp:  # not ours to answer; a lock-step link counts the sensor frames handled
                self.stats.xcp.count(frame)
            else:
                self.stats.received += 1
            checked = self.codec.check(frame, self.stats.rx)
            if checked is not None and checked[0] in (DRIVER, WHEELS, GYRO):
                counter = frame.data[6] >> 4
                self._pending[checked[0]] = (counter, checked[1])
                self._try_set(now)
        while self._outbox and self._outbox[0][0] <= now:
            transmit(self.bus, self._outbox.popleft()[1], self.stats)
        if not self.simulated_clock and now >= self._next_period:  # the ECU's own period
            self._next_period = max(self._next_period + TICK_S, now)
            self._period(now)

    def _try_set(self, now: float) -> None:
        parts = [self._pending.get(name) for name in (DRIVER, WHEELS, GYRO)]
        if any(p is None for p in parts) or len({p[0] for p in parts if p}) != 1:
            return
        driver, wheels, gyro = (p[1] for p in parts if p)
        self._set_counter = parts[1][0] if parts[1] else 0
        self._pending.clear()
        self._periods_silent = 0
        self.stats.sets += 1
        m = self.codec.measurements(driver, wheels, gyro)
        if self.safe_mode:
            if self.wheel_turned(m.steering_angle_deg):
                self._send(self._safe_command(), now)
                return
            self.safe_mode = False
            self.controller.reset()
        command = self.controller.step(m, self._ticks * TICK_S)
        self._ticks += 1
        if self.drop_every and self._ticks % self.drop_every == 0:
            return
        for _ in range(self.answers_per_set):
            self._send(command, now)

    def _safe_command(self) -> Command:
        return Command(mode=Mode.TRN_EMERGENCY, fault=Fault.SENSOR_FRAMES_TIMEOUT)

    def _send(self, command: Command, now: float) -> None:
        frame = self.codec.encode_command(command, self._counter, self._set_counter)
        self._counter = (self._counter + 1) & 0xF
        if self.answer_delay_s > 0:
            self._outbox.append((now + self.answer_delay_s, frame))
        else:
            transmit(self.bus, frame, self.stats)


def start_ecu_thread(node: EcuLike) -> threading.Thread:
    thread = threading.Thread(target=node.run, name="hstv-ecu", daemon=True)
    thread.start()
    return thread
