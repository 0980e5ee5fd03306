"""docs/can-interface.md, generated from hstv.dbc (``hstv-hil can doc``)."""

from __future__ import annotations

import dataclasses
from typing import Any

from hstv_hil.canbus.bus import BITRATES
from hstv_hil.canbus.codec import (
    COMMAND,
    DRIVER,
    GYRO,
    SENSOR_MESSAGES,
    WHEELS,
    XCP_CMD_ID,
    XCP_RES_ID,
    load_database,
)
from hstv_hil.canbus.limits import LinkLimits, limit_flag
from hstv_hil.canbus.linkstats import (
    ECU_TIMEOUT_CYCLES,
    OWN_CLOCK_WAIT_S,
    SIMULATED_CLOCK_WAIT_S,
    LinkPolicy,
)
from hstv_hil.canbus.nodes import UNPAIRED_TICKS
from hstv_hil.signals import Fault


def _fmt(v: Any) -> str:
    return "" if v is None else f"{v:g}" if isinstance(v, float) else str(v)


def _limits() -> list[tuple[str, float, str, str]]:
    """(name, default, unit, doc) of each verdict limit."""
    return [
        (f.name, float(f.default), f.metadata["unit"], f.metadata["doc"])  # type: ignore[arg-type]
        for f in dataclasses.fields(LinkLimits)
    ]


def _protocol() -> list[str]:
    p = LinkPolicy()
    gear = next(s for s in load_database().get_message_by_name(DRIVER).signals if s.name == "Gear")
    rates = ", ".join(f"{b // 1000} k" for b in BITRATES)
    return [
        "",
        "## The protocol",
        "",
        f"**Sensor set.** Each 10 ms tick the simulator sends {', '.join(SENSOR_MESSAGES)}, in",
        "that order, all three with the same alive counter: that counter names the set. A set",
        f"is complete when all three have arrived with the same counter; {GYRO} is always sent,",
        f"also without a gyro or with an invalid one (then YawRate = 0 and {WHEELS}.GyroValid",
        "= 0; likewise each wheel or engine speed is 0 with its Valid bit 0 when invalid).",
        "",
        f"**Answer.** The ECU answers each complete set with exactly one {COMMAND}, its",
        "SensorCounter = the set's counter (the echo). More than one answer to a set is counted",
        "(`excess_commands`) and named once; the first is applied.",
        "",
        "**Counters.** Each message has its own alive counter, +1 (mod 16) per frame. A",
        "receiver rejects a frame whose counter repeats the previous one of that message (a",
        "frozen sender: `counter_repeats`) and accepts but counts one that skips",
        "(`counter_jumps`: frames lost in between). Wrong checksum or length: rejected and",
        "counted.",
        "",
        "**Age, late, stale (the simulator's side).** A command's age is the number of ticks",
        "since the set it answers was sent. The best possible is 0 in lock-step and 1",
        "free-running (the simulator takes what arrived before it sends the next set). Older",
        f"than that is *late* (`late_ticks`). At {p.stale_ticks} ticks it is *stale*",
        f"(`stale_ticks`, `--stale-ticks`): the fallback applies, `{p.fallback}` by default:",
        f"the stale command is held until {p.zero_after_ticks} ticks old, then the swashplate",
        "command goes to 0 (`--fallback zero`: at once). A tick with no ECU command applied (none",
        "yet, or h set to 0) is *link-down*. The record",
        "says for each tick: `link_ok`, `command_age_ticks`, `command_source` (0 in-process,",
        "1 ecu, 2 fallback); `mode` and `fault` are as last received, `pump_h_cmd` as applied.",
        "",
        "**Verdict** (`hil`, exit 1 on FAIL, the figures over their limits first). It fails",
        "when no ECU answered, or when any of these is over its limit:",
        "",
        "| figure | limit (default) | flag |",
        "|---|---|---|",
        *(
            f"| {doc} | {value:g} {unit} | `{limit_flag(name)}` |"
            for name, value, unit, doc in _limits()
        ),
        "",
        "The answer latency is the wall time from a set's last frame sent to the first answer",
        "to it on the bus (`answer_latency_ms_p50` / `_p99` / `_max`); it is judged only for an",
        "ECU on its own clock (`hil`, `--controller can`): an in-process ECU's clock is simulated.",
        "`ecu_safe_mode_ticks` counts the ticks whose received command said",
        f"{Fault.SENSOR_FRAMES_TIMEOUT.label}: the ECU starved of sensor sets.",
        "",
        "**Deadlines.** Free-running, an answer must arrive within the tick (10 ms) to be",
        "applied at age 1. In lock-step each tick waits for the answer to its own set while",
        f"the link is up, from the tick's start: {OWN_CLOCK_WAIT_S * 1000:g} ms for an ECU on its",
        "own clock (the period it has to answer in, but the plant's step: the sets stay on",
        "their 10 ms grid whatever the ECU does, and a lost answer or set never starves it of",
        f"sets before its {ECU_TIMEOUT_CYCLES * 10} ms timeout), {SIMULATED_CLOCK_WAIT_S:g} s for",
        "an in-process ECU whose clock the",
        "simulator drives (`--answer-timeout` sets either); only half a tick (5 ms) once a",
        "tick went unanswered, so that a silent ECU cannot stall",
        "simulated time; the ticks go on (the record stays contiguous, 10 ms apart) with the",
        "fallback applied. An ECU whose answers keep coming but never echo the set just sent",
        f"is named after {UNPAIRED_TICKS} such ticks. Free-running, such an ECU (SensorCounter",
        "staying put while the sets advance) is paired by arrival, as the DBC allows, with a",
        "warning.",
        "",
        "**Lock-step pacing.** `hil --lockstep` is paced on the wall clock at 100 Hz and waits",
        "each tick for the answer: a slow answer delays the tick (the lateness says by how",
        "much), it is not counted late. `run --controller virtual-ecu` (the software ECU, CI)",
        "runs lock-step as fast as the two threads allow.",
        "",
        f"**The ECU's safe mode** (the software ECU, `hstv-hil ecu`): {ECU_TIMEOUT_CYCLES} cycles",
        f"({ECU_TIMEOUT_CYCLES * 10} ms) without a",
        f"complete set put it in trn_emergency with fault {Fault.SENSOR_FRAMES_TIMEOUT.label}",
        "and h = 0. It keeps sending that command every 10 ms while no set arrives (echoing",
        "the last set's counter: the simulator does not count these as excess), and leaves",
        "the safe mode only when sets are back and the steering wheel is in neutral.",
        "",
        f"**Ranges.** Gear: {gear.minimum:g} (reverse) .. {gear.maximum:g}, 0 = neutral; a",
        "vehicle file has up to 7 forward gears, and a gear beyond the",
        f"ECU's calibration is fault {Fault.GEAR_UNKNOWN.label} (code",
        f"{int(Fault.GEAR_UNKNOWN)}). Every other signal's range is in the tables below; the",
        "sender clips to it.",
        "",
        f"**Bitrates.** {rates} bit/s (`--bitrate`); the DBC's default below.",
    ]


def interface_markdown() -> str:
    db = load_database()
    lines = [
        "# CAN interface (generated from `src/hstv_hil/canbus/hstv.dbc`)",
        "",
        "Do not edit: `hstv-hil can doc --out docs/can-interface.md` writes this page from the",
        "DBC, and a test fails when the two differ. Load the DBC itself (`hstv-hil can dbc >",
        "hstv.dbc`) into your tools (CANalyzer, PCAN-Explorer, CANdb++, cantools, canmatrix):",
        "it is the contract.",
        "",
        str(db.dbc.attributes["BusType"].value)
        + " bus, "
        + f"{int(db.dbc.attributes['Baudrate'].value) // 1000} kbit/s by default (250 k and 1 M "
        "selectable), 29-bit identifiers, J1939 Proprietary-B PGNs, priority 6.",
        "",
        "Every message is sent every 10 ms and carries an alive counter and a checksum (see",
        "their signal comments). The rules both ends follow are in [The protocol](#the-protocol)",
        "below; the figures there come from the link's own constants.",
    ]
    lines += _protocol()
    lines += ["", "## Nodes", "", "| node | role |", "| --- | --- |"]
    lines += [f"| {n.name} | {n.comment} |" for n in db.nodes]
    lines += [
        "",
        "## Messages",
        "",
        "| message | identifier | PGN | sender | receivers | cycle | bytes | what |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m in db.messages:
        pgn = (m.frame_id >> 8) & 0x3FFFF
        lines.append(
            f"| {m.name} | 0x{m.frame_id:08X} | 0x{pgn:04X} | {', '.join(m.senders)} | "
            f"{', '.join(sorted(m.receivers))} | {m.cycle_time} ms | {m.length} | {m.comment} |"
        )
    for m in db.messages:
        lines += [
            "",
            f"### {m.name} (0x{m.frame_id:08X})",
            "",
            "| signal | start bit | bits | signed | factor | offset | min | max | unit | values "
            "| meaning |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for s in m.signals:
            values = ", ".join(f"{k} = {v}" for k, v in (s.choices or {}).items())
            lines.append(
                f"| {s.name} | {s.start} | {s.length} | {'yes' if s.is_signed else 'no'} | "
                f"{_fmt(s.scale)} | {_fmt(s.offset)} | {_fmt(s.minimum)} | {_fmt(s.maximum)} | "
                f"{s.unit or ''} | {values} | {s.comment or ''} |"
            )
    lines += [
        "",
        "All signals little-endian (Intel). Counter is bits 52-55 (byte 6, high nibble) and",
        "Checksum byte 7 in every message.",
        "",
        "## XCP on CAN",
        "",
        "The ECU image (`hstv_xcp.h`: `ecu --sil`, an exported ECU) also answers XCP on this bus",
        "(docs/xcp.md; the DBC's own comment says the same). Its frames are not messages of the",
        "DBC: their layout is XCP's, 1 to 8 bytes, standard 11-bit identifiers, lower in",
        "priority than every frame above. The simulator and the software ECUs count them apart",
        "(never as unknown identifiers).",
        "",
        "| direction | identifier | carries |",
        "| --- | --- | --- |",
        f"| master -> ECU | 0x{XCP_CMD_ID:03X} | commands (CMD) |",
        f"| ECU -> master | 0x{XCP_RES_ID:03X} | responses, errors, DAQ samples (DTOs) |",
        "",
    ]
    return "\n".join(lines)
