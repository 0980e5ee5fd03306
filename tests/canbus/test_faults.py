"""CAN faults: each injected fault is detected, counted and survived, and no tick is lost."""

from __future__ import annotations

import itertools
from pathlib import Path

import can
import numpy as np
import pytest

from hstv_hil.canbus.inject import InjectRule, parse_rule
from hstv_hil.canbus.linkstats import LinkPolicy
from hstv_hil.canbus.nodes import CanLink, EcuNode, start_ecu_thread
from hstv_hil.closedloop import ClosedLoop, ClosedLoopRun, driver_at, run_scenario
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import VehicleParams
from hstv_hil.realtime.links import Link, open_link
from hstv_hil.realtime.session import Session
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.timetable import Scenario, load_scenario
from hstv_hil.signals import Fault, Mode

_channels = itertools.count(1)


def controller() -> Controller:
    config, cal = load_controller("paper")
    return Controller(config, cal)


def lockstep_run(
    vehicle: VehicleParams, rules: list[InjectRule], scenario: str = "step-steer-wheel"
) -> tuple[ClosedLoopRun, Link]:
    link = open_link(
        "virtual-ecu",
        controller(),
        lockstep=True,
        inject=rules,
        ecu_timeout=False,
        policy=LinkPolicy(answer_timeout_s=0.05),
    )
    try:
        run = run_scenario(vehicle, link.source, load_scenario(scenario))
    finally:
        link.close()
    return run, link


@pytest.fixture(scope="module")
def clean(vehicle: VehicleParams) -> ClosedLoopRun:
    return lockstep_run(vehicle, [])[0]


def ticks_of(run: ClosedLoopRun) -> int:
    return int(run.channels["mode"].shape[0])


def test_clean_lockstep_link_matches_in_process(
    vehicle: VehicleParams, clean: ClosedLoopRun
) -> None:
    """Only the DBC's quantisation differs. In the steady turn the yaw rate agrees within
    0.2 %; in the wheel step's transient within 3 % (the controller's switching logic, the
    rate limit and the conditional integration, turns tiny input differences into a shift of
    a tick or two)."""
    ref = run_scenario(vehicle, controller(), load_scenario("step-steer-wheel"))
    wz, wz_ref = clean.trajectory.states[:, 2], ref.trajectory.states[:, 2]
    peak = np.max(np.abs(wz_ref))
    assert np.max(np.abs(wz - wz_ref)) < 0.03 * peak
    assert np.max(np.abs(wz[300:] - wz_ref[300:])) < 0.002 * peak


def test_command_timeout_puts_the_swashplate_to_zero_and_recovers(vehicle: VehicleParams) -> None:
    rule = InjectRule(kind="drop", message="ECU_Command", start_s=2.0, end_s=2.2)
    run, link = lockstep_run(vehicle, [rule])
    h = run.channels["pump_h_cmd"]
    assert ticks_of(run) == 400  # no tick lost
    assert link.can_link is not None
    stats = link.can_link.stats
    assert stats.fallbacks == 1 and stats.unanswered_ticks == 20
    # ages 1 and 2 (stale): the last command is held; from age 3: zero, until tick 220
    assert stats.stale_ticks == 19 and stats.link_down_ticks == 18 and stats.late_ticks == 20
    assert h[201] == pytest.approx(h[199]) and h[202] == 0.0 and np.all(h[202:220] == 0.0)
    assert h[230] > 0.2  # back to the controller's command after the window


def test_sensor_frame_timeout_sends_the_ecu_to_safe_mode(
    vehicle: VehicleParams, tmp_path: Path
) -> None:
    """Free-running, real time: the wheel-speed frame disappears for 0.3 s while the wheel is
    turned. The ECU goes to trn_emergency with sensor_frames_timeout and h = 0, and stays
    there (the wheel is turned) until the wheel is centred; then steers normally again."""
    text = (
        'name = "dropout"\nduration_s = 5.0\n[initial]\nspeed_kmh = 20.0\ngear = "2"\n'
        "[channels.accelerator]\nt_s = [0.0]\nvalue = [0.5]\n"
        "[channels.steering_deg]\nt_s = [0.0, 0.5, 1.0, 2.8, 3.2, 3.8, 4.2]\n"
        "value = [0.0, 0.0, 20.0, 20.0, 0.0, 0.0, 20.0]\n"
    )
    (tmp_path / "d.toml").write_text(text)
    scenario = load_scenario(str(tmp_path / "d.toml"))
    rule = InjectRule(kind="drop", message="SIM_WheelEngine", start_s=1.5, end_s=1.8)
    link = open_link("virtual-ecu", controller(), lockstep=False, inject=[rule])
    try:
        session = Session(
            vehicle,
            link.source,
            realtime=True,
            initial=scenario.initial_state(vehicle),
            script=scenario.driver_timeline(vehicle),
        )
        with session:
            assert session.wait_finished(20.0)
        rows = session.read_since(0).rows
    finally:
        link.close()
    assert rows.shape[0] == 500
    mode, fault, h = (rows[:, COLUMN[n]] for n in ("mode", "fault", "pump_h_cmd"))
    safe = slice(160, 300)  # 1.6 s .. 3.0 s: frames gone, then back but the wheel turned
    assert np.all(mode[safe] == Mode.TRN_EMERGENCY)
    assert np.all(fault[safe] == Fault.SENSOR_FRAMES_TIMEOUT)
    assert np.all(h[safe] == 0.0)
    assert mode[480] == Mode.TRN_DEFAULT and fault[480] == 0 and h[480] > 0.1
    assert link.ecu is not None and not link.ecu.safe_mode


@pytest.mark.parametrize(
    ("rule", "side", "counter"),
    [
        (
            InjectRule(
                kind="corrupt", message="ECU_Command", what="checksum", start_s=1.5, end_s=1.52
            ),
            "sim",
            "wrong_checksum",
        ),
        (
            InjectRule(kind="corrupt", message="SIM_Gyro", what="length", start_s=1.5, end_s=1.52),
            "ecu",
            "wrong_length",
        ),
        (
            InjectRule(
                kind="corrupt", message="SIM_DriverInput", what="counter", start_s=1.5, end_s=1.52
            ),
            "ecu",
            "counter_repeat",
        ),
        (
            InjectRule(kind="freeze", message="SIM_WheelEngine", start_s=1.5, end_s=1.52),
            "ecu",
            "counter_repeat",
        ),
    ],
)
def test_bad_frames_are_rejected_counted_and_survived(
    vehicle: VehicleParams, rule: InjectRule, side: str, counter: str
) -> None:
    run, link = lockstep_run(vehicle, [rule])
    assert ticks_of(run) == 400
    assert link.can_link is not None and link.ecu is not None
    rx = (link.can_link if side == "sim" else link.ecu).stats.rx
    assert getattr(rx, counter) == 2
    stats = link.can_link.stats
    assert stats.fallbacks == 0 and stats.unanswered_ticks == 2 and stats.link_down_ticks == 0
    assert run.channels["pump_h_cmd"][300] > 0.2  # still steering


def test_garbage_bursts_change_nothing(vehicle: VehicleParams, clean: ClosedLoopRun) -> None:
    """20 random frames (random identifiers and lengths) every tick for 1 s."""
    rule = InjectRule(kind="garbage", count=20, start_s=1.0, end_s=2.0)
    run, link = lockstep_run(vehicle, [rule])
    assert link.ecu is not None
    rx = link.ecu.stats.rx
    assert rx.unknown_id + rx.wrong_length + rx.wrong_checksum == 2000
    np.testing.assert_array_equal(run.trajectory.states, clean.trajectory.states)


def test_delayed_commands_are_late_and_counted(vehicle: VehicleParams) -> None:
    rule = InjectRule(kind="delay", message="ECU_Command", ticks=1, start_s=1.5, end_s=1.6)
    run, link = lockstep_run(vehicle, [rule])
    assert ticks_of(run) == 400 and link.can_link is not None
    stats = link.can_link.stats
    # each delayed answer is taken a tick late: age 1, late but not stale, nothing zeroed
    assert stats.late_ticks == 10 and stats.max_age == 1
    assert stats.stale_ticks == 0 and stats.link_down_ticks == 0


@pytest.mark.parametrize(
    ("kind", "sensor", "fault"),
    [
        ("stuck_sensor", "wheel_left", Fault.WHEEL_LEFT_STUCK),
        ("dead_sensor", "wheel_right", Fault.WHEEL_RIGHT_MISSING),
        ("dead_sensor", "engine", Fault.ENGINE_MISSING),
    ],
)
def test_sensor_faults_reach_the_ecus_fault_detection(
    vehicle: VehicleParams, kind: str, sensor: str, fault: Fault
) -> None:
    """The ECU (not the simulator) sees a stuck or dead sensor and enters trn_emergency."""
    rule = InjectRule(kind=kind, sensor=sensor, start_s=0.9)
    run, _ = lockstep_run(vehicle, [rule])
    modes, faults = run.channels["mode"], run.channels["fault"]
    assert ticks_of(run) == 400
    assert modes[-1] == Mode.TRN_EMERGENCY and faults[-1] == fault
    assert Mode.TRN_EMERGENCY not in set(modes[:90])


def test_an_ecu_that_restarts_mid_run_is_survived(vehicle: VehicleParams) -> None:
    channel = f"restart-{next(_channels)}"
    plant_bus = can.Bus(interface="virtual", channel=channel)
    link = CanLink(plant_bus, lockstep=True, policy=LinkPolicy(answer_timeout_s=0.05))
    scenario: Scenario = load_scenario("step-steer-wheel")
    loop = ClosedLoop(vehicle, link)
    loop.reset(scenario.initial_state(vehicle))
    timeline = scenario.driver_timeline(vehicle)

    def start_ecu() -> tuple[EcuNode, object]:
        c = controller()
        node = EcuNode(can.Bus(interface="virtual", channel=channel), c, c.config.law.is_turned)
        return node, start_ecu_thread(node)

    hs = []
    node, thread = start_ecu()
    for i in range(400):
        if i == 150:  # the ECU dies ...
            node.stop()
            thread.join()  # type: ignore[attr-defined]
            node.bus.shutdown()
        if i == 170:  # ... and comes back with fresh state and counters
            node, thread = start_ecu()
        hs.append(loop.tick(driver_at(timeline, i))[1].pump_h)
    node.stop()
    thread.join()  # type: ignore[attr-defined]
    node.bus.shutdown()
    plant_bus.shutdown()
    assert len(hs) == 400
    assert link.stats.fallbacks == 1 and link.stats.rx.counter_jump >= 1
    assert all(h == 0.0 for h in hs[153:170]) and hs[399] > 0.2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("drop:message=ECU_Command,start_s=2,end_s=2.1", None),
        ("explode:message=ECU_Command", "kind = 'explode'"),
        ("drop:message=Nope", "message = 'Nope'"),
        ("drop:message=ECU_Command,start_s=x", "start_s = 'x' is not a number"),
        ("stuck_sensor:sensor=wheel_middle", "sensor = 'wheel_middle'"),
        ("garbage:count=-5", "count = -5: must be >= 1 and <= 100 frames"),
        ("garbage:count=2000", "count = 2000: must be >= 1 and <= 100 frames"),
        ("delay:message=ECU_Command,ticks=-2", "ticks = -2: must be >= 1 ticks"),
    ],
)
def test_inject_rules_from_the_command_line(text: str, message: str | None) -> None:
    if message is None:
        rule = parse_rule(text)
        assert (rule.kind, rule.message, rule.start_s, rule.end_s) == (
            "drop",
            "ECU_Command",
            2,
            2.1,
        )
    else:
        with pytest.raises(ConfigError, match=message):
            parse_rule(text)


def test_delayed_sensor_frames_still_reach_the_ecu(vehicle: VehicleParams) -> None:
    """A delayed outgoing frame is sent later, not lost: the ECU receives every sensor frame
    (3 per tick) and answers the sets it can complete."""
    rule = InjectRule(kind="delay", message="SIM_Gyro", ticks=2, start_s=1.5, end_s=1.55)
    run, link = lockstep_run(vehicle, [rule])
    assert ticks_of(run) == 400 and link.ecu is not None and link.can_link is not None
    assert link.ecu.stats.received == 3 * 400
    assert link.can_link.stats.unanswered_ticks == 5  # the five sets without their gyro frame


def test_a_dropped_answer_does_not_stall_the_lockstep(vehicle: VehicleParams) -> None:
    """ECU_Command dropped for 0.5 s (an injected fault on the simulator's side): the answers
    reach the bus, so no tick waits out its answer timeout for them (the ECU, on its own clock
    across a real bus, would otherwise go without sensor sets and enter its safe mode: issue
    26); each dropped tick is unanswered and the fallback's hold applies."""
    rule = parse_rule("drop:message=ECU_Command,start_s=1.0,end_s=1.5")
    run, link = lockstep_run(vehicle, [rule])
    assert link.can_link is not None
    stats = link.can_link.stats
    assert stats.answer_timeouts == 0
    assert stats.unanswered_ticks == 50
    assert ticks_of(run) == ticks_of(lockstep_run(vehicle, [])[0])
