"""The simulator's judgement of ECU commands: age from the SensorCounter echo, late, stale,
the fallback policy, excess answers and an ECU that does not echo. A scripted ECU (a thread
on python-can's virtual bus) answers each set as told. Free-running, the test steps the link
only once the ECU has answered the set before (a condition, not a sleep), so every age is
exact whatever the machine's load."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable, Iterator

import can
import pytest

from hstv_hil.canbus.codec import Codec
from hstv_hil.canbus.limits import LinkLimits
from hstv_hil.canbus.linkstats import LinkPolicy
from hstv_hil.canbus.nodes import UNPAIRED_TICKS, CanLink
from hstv_hil.config import ConfigError
from hstv_hil.signals import Command, CommandOrigin, Measurements

_channels = itertools.count(1)
# a set's counter -> the SensorCounter values to answer it with (one command each)
Answers = Callable[[int], list[int]]


class ScriptedEcu:
    def __init__(self, channel: str, answers: Answers) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.codec = Codec()
        self.answers = answers
        self.sets = 0  # sets answered so far (all their commands sent)
        self.answered = threading.Condition()
        self._stop = threading.Event()
        self._counter = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        gyro = self.codec.frame_id("SIM_Gyro")
        while not self._stop.is_set():
            frame = self.bus.recv(0.01)
            if frame is None or frame.arbitration_id != gyro:
                continue  # the gyro frame closes a set
            for echo in self.answers(frame.data[6] >> 4):
                command = Command(pump_h=0.01 * (echo + 1))
                self.bus.send(self.codec.encode_command(command, self._counter, echo))
                self._counter = (self._counter + 1) & 0xF
            with self.answered:
                self.sets += 1
                self.answered.notify_all()

    def wait_sets(self, n: int) -> None:
        with self.answered:
            assert self.answered.wait_for(lambda: self.sets >= n, timeout=30.0)

    def close(self) -> None:
        self._stop.set()
        self.thread.join()
        self.bus.shutdown()


Make = Callable[..., tuple[CanLink, ScriptedEcu]]


@pytest.fixture
def scripted() -> Iterator[Make]:
    opened: list[tuple[CanLink, ScriptedEcu]] = []

    def make(
        answers: Answers, lockstep: bool = False, **policy: object
    ) -> tuple[CanLink, ScriptedEcu]:
        channel = f"link-{next(_channels)}"
        ecu = ScriptedEcu(channel, answers)
        bus = can.Bus(interface="virtual", channel=channel)
        link = CanLink(bus, lockstep=lockstep, policy=LinkPolicy(**policy))  # type: ignore[arg-type]
        link.events = []  # type: ignore[attr-defined]
        link.on_event = lambda _kind, message: link.events.append((link.stats.ticks, message))  # type: ignore[attr-defined]
        opened.append((link, ecu))
        return link, ecu

    yield make
    for link, ecu in opened:
        ecu.close()
        link.bus.shutdown()


def run(link: CanLink, ecu: ScriptedEcu, ticks: int) -> list[tuple[Command, float, CommandOrigin]]:
    out = []
    for i in range(ticks):
        cmd = link.step(Measurements(), i * 0.01)
        out.append((cmd, link.link_state.age_ticks, link.link_state.origin))
        if not link.lockstep:
            ecu.wait_sets(i + 1)
    return out


def events(link: CanLink) -> list[tuple[int, str]]:
    return link.events  # type: ignore[attr-defined, no-any-return]


def test_a_prompt_answer_is_one_tick_old_free_running(scripted: Make) -> None:
    link, ecu = scripted(lambda c: [c])
    out = run(link, ecu, 40)
    assert out[0][2] is CommandOrigin.FALLBACK and out[0][0].pump_h == 0  # nothing yet
    assert all(age == 1 and origin is CommandOrigin.ECU for _, age, origin in out[1:])
    assert round(out[1][0].pump_h, 3) == 0.01  # the answer to set 0
    st = link.stats
    assert (st.stale_ticks, st.late_ticks, st.excess_commands, st.link_down_ticks) == (0, 0, 0, 1)


def test_answers_one_set_behind_are_late_and_stale_and_held(scripted: Make) -> None:
    """The ECU answers each set with the previous set's counter: 2 ticks old when applied,
    late and (from 2) stale; the hold policy keeps the command (h = 0 only from age 3)."""
    link, ecu = scripted(lambda c: [(c - 1) & 0xF])
    out = run(link, ecu, 30)[2:]
    assert all(age == 2 and origin is CommandOrigin.FALLBACK for _, age, origin in out)
    assert all(cmd.pump_h > 0 for cmd, _, _ in out)
    st = link.stats
    assert st.stale_ticks == 28 and st.late_ticks == 28 and st.link_down_ticks == 2
    assert [m for _, m in events(link)][-1] == "ECU command stale (2 ticks old, limit 2): held"


def test_answers_two_sets_behind_put_the_swashplate_to_zero(scripted: Make) -> None:
    link, ecu = scripted(lambda c: [(c - 2) & 0xF])
    out = run(link, ecu, 30)[3:]
    assert all(age == 3 and cmd.pump_h == 0 for cmd, age, _ in out)
    assert link.stats.fallbacks == 1 and link.stats.link_down_ticks == 30
    assert "(stale from 2, h = 0 from 3): swashplate to 0" in events(link)[-1][1]


def test_the_zero_fallback_acts_at_the_stale_limit(scripted: Make) -> None:
    link, ecu = scripted(lambda c: [(c - 1) & 0xF], fallback="zero")
    out = run(link, ecu, 20)[2:]
    assert all(cmd.pump_h == 0 and origin is CommandOrigin.FALLBACK for cmd, _, origin in out)
    relaxed, ecu = scripted(lambda c: [(c - 1) & 0xF], stale_ticks=3, zero_after_ticks=3)
    out = run(relaxed, ecu, 20)[2:]
    assert all(origin is CommandOrigin.ECU and cmd.pump_h > 0 for cmd, _, origin in out)


def test_ten_answers_per_set_are_excess_and_named_once(scripted: Make) -> None:
    link, ecu = scripted(lambda c: [c] * 10)
    out = run(link, ecu, 20)
    assert all(origin is CommandOrigin.ECU for _, _, origin in out[1:])
    assert link.stats.excess_commands == 9 * 20 - 9  # the last set's extras are not yet read
    assert sum("more than one ECU_Command" in m for _, m in events(link)) == 1


def test_an_ecu_that_does_not_echo_is_named_in_lockstep(scripted: Make) -> None:
    """SensorCounter always 0: lock-step cannot pair answers with sets. The first tick waits
    the answer timeout, later ones half a tick; the cause is named after UNPAIRED_TICKS
    ticks with answers but none for the set just sent, and the fallback mostly zeroes h."""
    link, ecu = scripted(lambda c: [0], lockstep=True, answer_timeout_s=0.3)
    out = run(link, ecu, 40)
    named = [tick for tick, m in events(link) if "does not echo" in m]
    assert len(named) == 1 and UNPAIRED_TICKS <= named[0] <= 10
    # a constant echo matches the set that happens to carry counter 0 (every 16th tick):
    # fresh for 2 ticks, held at 2, zero for the other 13
    zeroed = sum(cmd.pump_h == 0 for cmd, _, _ in out[4:])
    assert zeroed >= 0.7 * len(out[4:])


def test_an_ecu_that_does_not_echo_runs_free_running_paired_by_arrival(scripted: Make) -> None:
    """The DBC: an ECU that does not fill SensorCounter can only run free-running. There its
    commands are paired by arrival (age 1) once the echo stayed put UNPAIRED_TICKS times, with
    a warning; before that a constant echo is read as an old set (held, then zeroed)."""
    link, ecu = scripted(lambda c: [0])
    out = run(link, ecu, 400)
    named = [tick for tick, m in events(link) if "paired by arrival" in m]
    assert len(named) == 1 and named[0] <= UNPAIRED_TICKS + 2
    after = out[named[0] + 1 :]
    assert all(age == 1 and origin is CommandOrigin.ECU for _, age, origin in after)
    assert link.stats.verdict(LinkLimits(), own_clock=True)[0]


def test_the_verdict_names_each_figure_over_its_limit(scripted: Make) -> None:
    """Ten answers a set: 900 % excess fails; late answers fail the late limit; both lines
    put the figure over its limit first and give the limit."""
    # the answer latency is the wall clock's: lifted, so that a busy machine's (11.96 ms
    # once in CI) does not come between the figures this test is about
    timeless = LinkLimits(latency_ms=1e6)
    link, ecu = scripted(lambda c: [c] * 10)
    run(link, ecu, 200)
    ok, line = link.stats.verdict(timeless, own_clock=True)
    assert not ok and line.startswith("FAIL: excess commands 895.50 % (limit 1 %), link")
    late, ecu = scripted(lambda c: [(c - 1) & 0xF], stale_ticks=3, zero_after_ticks=3)
    run(late, ecu, 200)
    ok, line = late.stats.verdict(timeless, own_clock=True)
    assert not ok and line.startswith("FAIL: late 99.00 % (limit 5 %), link down 1.00 %")
    assert late.stats.verdict(LinkLimits(late_pct=99.0, latency_ms=1e6), own_clock=True)[0]


def test_a_bad_policy_is_refused() -> None:
    with pytest.raises(ConfigError, match="fallback = 'drop'"):
        LinkPolicy(fallback="drop")
    with pytest.raises(ConfigError, match="zero_after_ticks = 1: must be >= stale_ticks"):
        LinkPolicy(stale_ticks=2, zero_after_ticks=1)


def answer_by_hand(ecu_bus: can.BusABC, codec: Codec) -> None:
    """Answer the set on the bus now, after the link's wait for it has run out."""
    gyro = codec.frame_id("SIM_Gyro")
    while (frame := ecu_bus.recv(1.0)) is not None:
        if frame.arbitration_id == gyro:
            echo = frame.data[6] >> 4
            ecu_bus.send(codec.encode_command(Command(pump_h=0.1), echo, echo))
            return


@pytest.mark.parametrize("delay_ticks", [0, 1])
def test_an_injected_delay_counts_from_the_set_an_answer_answers(delay_ticks: int) -> None:
    """Lock-step, every answer comes after its tick's wait (the ECU's own latency: late, age
    1). A one-tick delay fault holds an answer one tick from its set, not from when it came:
    still age 1, not 2 (a compliant ECU near the end of its period is not made stale)."""
    from hstv_hil.canbus.inject import parse_rule

    channel = f"late-{next(_channels)}"
    ecu_bus = can.Bus(interface="virtual", channel=channel)
    rules = [parse_rule(f"delay:message=ECU_Command,ticks={delay_ticks}")] if delay_ticks else []
    link = CanLink(
        can.Bus(interface="virtual", channel=channel),
        lockstep=True,
        policy=LinkPolicy(answer_timeout_s=0.001),
        inject=rules,
    )
    ages = []
    try:
        for i in range(20):
            link.step(Measurements(), i * 0.01)
            ages.append(link.link_state.age_ticks)
            answer_by_hand(ecu_bus, link.codec)
    finally:
        link.bus.shutdown()
        ecu_bus.shutdown()
    assert ages[2:] == [1] * 18
    assert link.stats.stale_ticks == 0 and link.stats.late_ticks == 19
