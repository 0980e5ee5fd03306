"""docs/can-interface.md, generated from hstv.dbc (``hstv-hil can doc``)."""

from __future__ import annotations

from typing import Any

from hstv_hil.canbus.codec import load_database


def _fmt(v: Any) -> str:
    return "" if v is None else f"{v:g}" if isinstance(v, float) else str(v)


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
        "their signal comments). A receiver rejects a frame with a wrong checksum or length and",
        "counts a counter that did not advance by one; 3 cycles (30 ms) without a valid frame is",
        "a timeout: the simulator returns the swashplate to zero, the ECU enters its safe mode.",
    ]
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
    ]
    return "\n".join(lines)
