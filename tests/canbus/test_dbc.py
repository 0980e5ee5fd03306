"""The DBC contract: loadable by cantools and canmatrix, counters and checksums, resolution."""

from __future__ import annotations

import math
from pathlib import Path

import canmatrix.formats
import pytest

from hstv_hil.canbus.codec import COMMAND, Codec, RxCounters, checksum, dbc_text, load_database
from hstv_hil.canbus.doc import interface_markdown
from hstv_hil.signals import Command, Fault, Measurements, Mode, SensorOk


def test_cantools_and_canmatrix_load_the_same_messages(tmp_path: Path) -> None:
    db = load_database()
    path = tmp_path / "hstv.dbc"
    path.write_text(dbc_text())
    cm = canmatrix.formats.loadp_flat(str(path))
    assert {f.name for f in cm.frames} == {m.name for m in db.messages}
    for m in db.messages:
        frame = cm.frame_by_name(m.name)
        assert frame.arbitration_id.id == m.frame_id and frame.arbitration_id.extended
        assert {s.name for s in frame.signals} == {s.name for s in m.signals}
        assert frame.cycle_time == m.cycle_time == 10


def test_the_link_timing_is_the_dbcs() -> None:
    """The cycle, the ECU's sensor timeout and the lock-step wait come from the contract: the
    DBC's GenMsgCycleTime and its "3 cycles (30 ms)"; the wait is one cycle but the plant's
    step."""
    from hstv_hil.canbus.codec import TICK_S
    from hstv_hil.canbus.linkstats import ECU_TIMEOUT_CYCLES, OWN_CLOCK_WAIT_S, PLANT_MARGIN_S

    db = load_database()
    assert {m.cycle_time for m in db.messages} == {round(TICK_S * 1000)}
    cycles = ECU_TIMEOUT_CYCLES
    assert f"{cycles} cycles ({cycles * round(TICK_S * 1000)} ms)" in dbc_text()
    assert math.isclose(OWN_CLOCK_WAIT_S + PLANT_MARGIN_S, TICK_S)


def test_every_message_has_counter_and_checksum_and_j1939_ids() -> None:
    for m in load_database().messages:
        names = {s.name: s for s in m.signals}
        assert names["Counter"].start == 52 and names["Counter"].length == 4
        assert names["Checksum"].start == 56 and names["Checksum"].length == 8
        assert m.is_extended_frame and (m.frame_id >> 26) == 6  # priority 6
        assert 0xFF00 <= (m.frame_id >> 8) & 0xFFFF <= 0xFFFF  # Proprietary-B PGN
        assert m.comment and all(s.comment for s in m.signals)
        assert m.senders and m.receivers


def test_the_generated_interface_document_is_current() -> None:
    """docs/can-interface.md is `hstv-hil can doc --out docs/can-interface.md`."""
    doc = Path(__file__).parents[2] / "docs" / "can-interface.md"
    assert doc.read_text() == interface_markdown()


def test_round_trip_within_the_signal_resolution() -> None:
    codec = Codec()
    m = Measurements(
        steering_angle_deg=-17.37,
        turn_in_place=True,
        gear="R",
        accelerator=0.517,
        wheel_left_rad_s=-21.3337,
        wheel_right_rad_s=-19.001,
        engine_rad_s=183.456,
        yaw_rate_rad_s=-0.12345,
        sensor_ok=SensorOk.WHEEL_LEFT | SensorOk.ENGINE | SensorOk.GYRO,
    )
    rx = RxCounters()
    parts = {}
    for frame in codec.encode_measurements(m, 5):
        name, values = codec.check(frame, rx) or ("", {})
        parts[name] = values
    got = codec.measurements(parts["SIM_DriverInput"], parts["SIM_WheelEngine"], parts["SIM_Gyro"])
    assert got.gear == "R" and got.turn_in_place
    assert got.sensor_ok == m.sensor_ok
    assert abs(got.steering_angle_deg - m.steering_angle_deg) <= 0.01 + 1e-9  # half a bit
    assert abs(got.accelerator - m.accelerator) <= 0.002 + 1e-9
    assert abs(got.wheel_left_rad_s - m.wheel_left_rad_s) <= 0.002 + 1e-9
    assert got.wheel_right_rad_s == 0.0  # not valid at the source: sent as 0, flagged
    assert abs(got.engine_rad_s - m.engine_rad_s) <= 0.005 + 1e-9
    assert abs(got.yaw_rate_rad_s - m.yaw_rate_rad_s) <= 5e-5 + 1e-9
    c = Command(
        pump_h=-0.43217,
        gearbox_brake=True,
        mode=Mode.TRN_B2,
        fault=Fault.ENGINE_MISSING,
        curvature_req_1_m=0.01234,
    )
    name, values = codec.check(codec.encode_command(c, 9, 5), rx) or ("", {})
    back = codec.command(values)
    assert name == COMMAND and values["SensorCounter"] == 5
    assert back.mode is Mode.TRN_B2 and back.fault is Fault.ENGINE_MISSING and back.gearbox_brake
    assert (
        abs(back.pump_h - c.pump_h) <= 5e-5 + 1e-9 and abs(back.curvature_req_1_m - 0.01234) <= 5e-6
    )


def test_quantisation_is_far_below_the_stage2_budget() -> None:
    """Relative resolution at small but real signal levels (5 deg of wheel, 1 rad/s of speed
    difference, h = 0.05): all under 0.5 %, against the paper's 3-5 %."""
    db = load_database()
    res = {(m.name, s.name): s.scale for m in db.messages for s in m.signals}
    assert res[("SIM_DriverInput", "SteeringAngle")] / 2 / 5.0 < 0.005
    assert res[("SIM_WheelEngine", "WheelSpeedLeft")] / 1.0 < 0.005
    assert res[("ECU_Command", "PumpCommand")] / 2 / 0.05 < 0.005


def test_checksum_covers_payload_and_identifier() -> None:
    data = bytes([1, 2, 3, 4, 5, 6, 7, 0])
    assert checksum(0x18FF1080, data) != checksum(0x18FF1180, data)
    assert checksum(0x18FF1080, data) != checksum(0x18FF1080, bytes([1, 2, 3, 4, 5, 6, 8, 0]))


@pytest.mark.parametrize("value", [math.nan, math.inf, 1e9, -1e9])
def test_unrepresentable_values_are_clipped_or_flagged(value: float) -> None:
    codec = Codec()
    m = Measurements(wheel_left_rad_s=value, engine_rad_s=100.0)
    frames = codec.encode_measurements(m, 0)
    _, wheels = codec.check(frames[1], RxCounters()) or ("", {})
    if math.isfinite(value):
        assert abs(wheels["WheelSpeedLeft"]) == pytest.approx(131.07, abs=0.01)  # the limit
        assert wheels["WheelLeftValid"] == 1
    else:
        assert wheels["WheelLeftValid"] == 0


def test_the_packer_agrees_with_cantools_bit_for_bit() -> None:
    """hstv_hil packs frames itself (cantools costs ten times more per frame); for random
    values across and beyond every signal's range both give the same bytes, and decoding
    gives cantools' numbers back."""
    import random

    codec = Codec()
    rng = random.Random(7)
    for msg in codec.db.messages:
        packer = codec.packer(msg.name)
        for _ in range(300):
            values = {}
            for sig in msg.signals:
                span = sig.maximum - sig.minimum
                values[sig.name] = rng.uniform(sig.minimum - 0.1 * span, sig.maximum + 0.1 * span)
                if sig.scale == 1:
                    values[sig.name] = round(values[sig.name])
            counter = rng.randrange(16)
            ours = packer.frame_of([values[n] for n in packer.signal_names], counter).data
            clipped = {s.name: min(max(values[s.name], s.minimum), s.maximum) for s in msg.signals}
            clipped["Counter"], clipped["Checksum"] = counter, 0
            theirs = bytearray(msg.encode(clipped, strict=False))
            theirs[7] = checksum(msg.frame_id, theirs)
            assert ours == theirs, (msg.name, values)
            decoded = msg.decode(bytes(ours), decode_choices=False)
            assert packer.decode(ours) == pytest.approx(decoded, abs=1e-12)
