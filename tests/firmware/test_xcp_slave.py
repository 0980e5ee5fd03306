"""The XCP slave in C (hstv_xcp.c), frame by frame through the host library: the answers
the standard gives, memory outside the calibration page and the signals denied, a write
reaching the core whole at its next step, a page that would break the core undone, DAQ's
configuration errors and samples, generated command streams, and the ECU's commands bit for
bit the bare task's with XCP connected (idle, or measuring) on every steerable scenario."""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hstv_hil.canbus.codec import XCP_CMD_ID, XCP_RES_ID, Codec
from hstv_hil.cli import main
from hstv_hil.closedloop import controller_on, run_scenario
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.firmware import a2l
from hstv_hil.firmware.build import compiler
from hstv_hil.firmware.cconfig import calibration_fields, config_fields
from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import Command, Measurements
from tests.firmware.test_back_to_back import steerable

try:
    compiler()
    from hstv_hil.firmware.sil import _Compiled
except Exception as exc:
    pytest.skip(f"skipped: no C compiler / firmware build ({exc})", allow_module_level=True)

CONNECT, DISCONNECT, GET_STATUS, SYNCH = 0xFF, 0xFE, 0xFD, 0xFC
SET_MTA, UPLOAD, SHORT_UPLOAD, DOWNLOAD, DOWNLOAD_NEXT = 0xF6, 0xF5, 0xF4, 0xF0, 0xEF
FREE_DAQ, ALLOC_DAQ, ALLOC_ODT, ALLOC_ODT_ENTRY = 0xD6, 0xD5, 0xD4, 0xD3
SET_DAQ_PTR, WRITE_DAQ, SET_DAQ_LIST_MODE = 0xE2, 0xE1, 0xE0
START_STOP_DAQ_LIST, START_STOP_SYNCH = 0xDE, 0xDD
OK = b"\xff"
ERR_ACCESS_DENIED, ERR_SEQUENCE, ERR_DAQ_CONFIG = 0x24, 0x29, 0x2A
ERR_MEMORY_OVERFLOW, ERR_OUT_OF_RANGE, ERR_CMD_UNKNOWN = 0x30, 0x22, 0x20
MEASUREMENTS = Measurements(
    steering_angle_deg=20.0,
    gear="3",
    accelerator=0.5,
    wheel_left_rad_s=20.0,
    wheel_right_rad_s=22.0,
    engine_rad_s=200.0,
    yaw_rate_rad_s=0.1,
)


def u32(v: int) -> bytes:
    return struct.pack("<I", v)


class Image(_Compiled):
    """One hstv_ecu_t, its frames in and out."""

    def __init__(self, vehicle: str | None = None) -> None:
        if vehicle is None:
            config, cal = load_controller("paper")
        else:
            config, cal = controller_on(load_vehicle(vehicle), "paper")
        super().__init__(config, cal)
        self.ecu = self.ffi.new("hstv_ecu_t *")
        self.out = self.ffi.new(f"hstv_can_frame_t[{self.lib.HSTV_ECU_MAX_OUT}]")
        self.base = a2l.image_base(a2l.sil_library(), self.ffi.sizeof("hstv_ecu_t"))
        self.lib.hstv_ecu_init(self.ecu, self.c_calibration, self.c_config, self.base)
        self.codec = Codec()
        self.counter = 0
        characteristics, measurements = a2l.items(self.base)
        self.items = {i.name: i for i in characteristics + measurements}

    def frame(self, ident: int, data: bytes) -> list[tuple[int, bytes]]:
        n = self.lib.hstv_ecu_rx(self.ecu, ident, data, len(data), self.out)
        return [(self.out[i].id, bytes(self.ffi.buffer(self.out[i].data, self.out[i].len)))
                for i in range(n)]  # fmt: skip

    def xcp(self, *data: int) -> bytes | None:
        """A command's answer (None: the slave said nothing)."""
        answers = self.frame(XCP_CMD_ID, bytes(data))
        assert all(ident == XCP_RES_ID for ident, _ in answers)
        return answers[0][1] if answers else None

    def sensor_set(self, m: Measurements = MEASUREMENTS) -> list[tuple[int, bytes]]:
        out = []
        for f in self.codec.encode_measurements(m, self.counter):
            out += self.frame(f.arbitration_id, bytes(f.data))
        self.counter = (self.counter + 1) & 0xF
        return out

    def address(self, name: str) -> int:
        return self.items[name].address

    def write(self, name: str, data: bytes) -> list[bytes | None]:
        """SET_MTA, then DOWNLOAD in one master block."""
        answers = [self.xcp(SET_MTA, 0, 0, 0, *u32(self.address(name)))]
        head, rest = data[:6], data[6:]
        answers.append(self.xcp(DOWNLOAD, len(data), *head))
        while rest:
            answers.append(self.xcp(DOWNLOAD_NEXT, len(rest), *rest[:6]))
            rest = rest[6:]
        return answers


@pytest.fixture
def image() -> Image:
    image = Image()
    assert image.xcp(CONNECT, 0) == bytes([0xFF, 0x05, 0x80, 8, 8, 0, 1, 1])
    return image


def test_a_slave_not_connected_is_silent_and_the_basic_commands_answer() -> None:
    image = Image()
    assert image.xcp(GET_STATUS) is None  # not connected: nothing on the bus
    assert image.xcp(CONNECT, 0) is not None
    assert image.xcp(GET_STATUS) == bytes([0xFF, 0, 0, 0, 0, 0])
    assert image.xcp(SYNCH) == bytes([0xFE, 0x00])  # ERR_CMD_SYNCH, as the standard says
    assert image.xcp(0xC9) == bytes([0xFE, ERR_CMD_UNKNOWN])
    assert image.xcp(SET_MTA) == bytes([0xFE, 0x21])  # too short: ERR_CMD_SYNTAX
    assert image.xcp(DISCONNECT) == OK
    assert image.xcp(GET_STATUS) is None


def test_a_characteristic_reads_back_as_the_configuration_the_core_was_built_from(
    image: Image,
) -> None:
    """Every scalar of both structs, by its A2L address: the addresses are the core's."""
    config, cal = load_controller("paper")
    fields = {**{f"cal.{k}": v for k, v in calibration_fields(cal).items()},
              **{f"cfg.{k}": v for k, v in config_fields(config).items()}}  # fmt: skip
    for name, value in fields.items():
        if isinstance(value, list):
            continue
        item = image.items[name]
        size = 8 if item.datatype == "FLOAT64_IEEE" else 4
        kind = "<d" if size == 8 else "<i"
        answer = image.xcp(SHORT_UPLOAD, 4, 0, 0, *u32(item.address))
        assert answer is not None
        answer = answer[1:5]
        if size == 8:
            answer += image.xcp(UPLOAD, 4)[1:5]  # type: ignore[index]
        assert struct.unpack(kind, answer)[0] == value, name


def _regions(image: Image) -> list[tuple[int, int, bool]]:
    ffi, base = image.ffi, image.base
    return [
        (base + ffi.offsetof("hstv_ecu_t", "page"), ffi.sizeof("hstv_cal_page_t"), True),
        (base + ffi.offsetof("hstv_ecu_t", "signals"), ffi.sizeof("hstv_signals_t"), False),
        (base + ffi.offsetof("hstv_ecu_t", "names"), 24, False),
    ]


@settings(max_examples=300, deadline=None)
@given(offset=st.integers(-64, 16000), n=st.integers(1, 7), write=st.booleans())
def test_memory_is_reached_only_inside_its_regions(offset: int, n: int, write: bool) -> None:
    """Anywhere around the image, any size: allowed exactly where [a, a + n) lies in one
    region that allows it; everything else ERR_ACCESS_DENIED, and nothing changes."""
    image = Image()
    image.xcp(CONNECT, 0)
    address = (image.base + offset) & 0xFFFFFFFF
    allowed = any(
        start <= address and address + n <= start + size and (writable or not write)
        for start, size, writable in _regions(image)
    )
    before = bytes(image.ffi.buffer(image.ecu))
    if write:
        image.xcp(SET_MTA, 0, 0, 0, *u32(address))
        answer = image.xcp(DOWNLOAD, n, *bytes(range(1, n + 1))[:6]) if n <= 6 else None
        if n > 6:
            return  # a block: covered below
    else:
        answer = image.xcp(SHORT_UPLOAD, n, 0, 0, *u32(address))
    assert answer is not None
    if allowed:
        assert answer[0] == 0xFF
    else:
        assert answer == bytes([0xFE, ERR_ACCESS_DENIED])
        after = bytes(image.ffi.buffer(image.ecu))
        assert (
            after[: image.ffi.offsetof("hstv_ecu_t", "xcp")]
            == before[: image.ffi.offsetof("hstv_ecu_t", "xcp")]
        )


def test_a_block_write_reaches_the_core_whole_at_its_next_step(image: Image) -> None:
    core = image.ecu.task.controller.cfg
    assert core.k_max_1_m == 0.1
    value = struct.pack("<d", 0.0625)
    assert image.xcp(SET_MTA, 0, 0, 0, *u32(image.address("cfg.k_max_1_m"))) == OK
    assert image.xcp(DOWNLOAD, 8, *value[:6]) is None  # a block: no answer until its end
    image.sensor_set()  # a step while the block is half there: the core keeps the old value
    assert core.k_max_1_m == 0.1
    assert image.xcp(DOWNLOAD_NEXT, 2, *value[6:]) == OK
    assert core.k_max_1_m == 0.1  # not yet: at the next step
    image.sensor_set()
    assert core.k_max_1_m == 0.0625
    assert image.ecu.signals.cal_writes == 1
    # the step that saw it used it: k_req = u * k_max
    k_req = image.ecu.task.controller.k_req_1_m
    image.write("cfg.k_max_1_m", struct.pack("<d", 0.125))
    image.sensor_set()
    assert image.ecu.task.controller.k_req_1_m == pytest.approx(2 * k_req, rel=1e-12)


def test_a_block_out_of_sequence_is_refused(image: Image) -> None:
    image.xcp(SET_MTA, 0, 0, 0, *u32(image.address("cfg.k_max_1_m")))
    assert image.xcp(DOWNLOAD_NEXT, 2, 0, 0) == bytes([0xFE, ERR_SEQUENCE])
    assert image.xcp(DOWNLOAD, 8, 1, 2, 3, 4, 5, 6) is None
    assert image.xcp(DOWNLOAD_NEXT, 5, 0, 0) == bytes([0xFE, ERR_SEQUENCE])  # 2 were due


def test_a_page_that_would_break_the_core_is_undone_and_counted(image: Image) -> None:
    gears = image.ecu.task.controller.cal.forward_gears
    answers = image.write("cal.forward_gears", struct.pack("<i", 99))
    assert answers[-1] == OK  # the write itself lands in the page
    image.sensor_set()
    assert image.ecu.task.controller.cal.forward_gears == gears
    assert image.ecu.page.cal.forward_gears == gears  # the page is the core's again
    assert image.ecu.signals.cal_rejected == 1


def _daq(image: Image, entries: list[list[tuple[str, int]]], mode: int = 0x10) -> bytes | None:
    """Configure list 0 with these ODTs, select it; START_STOP_DAQ_LIST's answer."""
    assert image.xcp(FREE_DAQ) == OK
    assert image.xcp(ALLOC_DAQ, 0, 1, 0) == OK
    assert image.xcp(ALLOC_ODT, 0, 0, 0, len(entries)) == OK
    for i, odt in enumerate(entries):
        assert image.xcp(ALLOC_ODT_ENTRY, 0, 0, 0, i, len(odt)) == OK
    for i, odt in enumerate(entries):
        assert image.xcp(SET_DAQ_PTR, 0, 0, 0, i, 0) == OK
        for name, size in odt:
            assert image.xcp(WRITE_DAQ, 0xFF, size, 0, *u32(image.address(name))) == OK
    assert image.xcp(SET_DAQ_LIST_MODE, mode, 0, 0, 0, 0, 1, 0) == OK
    return image.xcp(START_STOP_DAQ_LIST, 2, 0, 0)


def test_daq_samples_every_step_with_its_timestamp(image: Image) -> None:
    answer = _daq(image, [[("k_req_1_m", 4)], [("pump_h", 4), ("mode", 1)]])
    assert answer == bytes([0xFF, 0])  # FIRST_PID 0
    assert image.xcp(START_STOP_SYNCH, 1) == OK
    assert image.xcp(GET_STATUS)[1] == 0x40  # type: ignore[index]  # DAQ_RUNNING
    for step in range(1, 40):
        frames = image.sensor_set()
        dtos = [data for ident, data in frames if ident == XCP_RES_ID]
        assert [d[0] for d in dtos] == [0, 1]
        assert struct.unpack("<H", dtos[0][1:3])[0] == step
        k_req = struct.unpack("<f", dtos[0][3:7])[0]
        assert k_req == pytest.approx(image.ecu.task.controller.k_req_1_m, rel=1e-6)
        assert dtos[1][5] == image.ecu.task.controller.mode
    assert image.xcp(START_STOP_SYNCH, 0) == OK
    assert not [f for f in image.sensor_set() if f[0] == XCP_RES_ID]


def test_daq_configuration_errors_are_refused(image: Image) -> None:
    # 2 timestamp bytes + 4 + 1 + 1 > 7: the first ODT cannot carry it; without them it can
    odt = [("k_req_1_m", 4), ("mode", 1), ("fault", 1)]
    assert _daq(image, [odt]) == bytes([0xFE, ERR_DAQ_CONFIG])
    assert _daq(image, [odt], mode=0) == bytes([0xFF, 0])
    assert _daq(image, [[("k_req_1_m", 4), ("pump_h", 4)]], mode=0) == bytes([0xFE, ERR_DAQ_CONFIG])
    assert image.xcp(FREE_DAQ) == OK
    assert image.xcp(ALLOC_ODT, 0, 0, 0, 1) == bytes([0xFE, ERR_OUT_OF_RANGE])  # no list yet
    assert image.xcp(ALLOC_DAQ, 0, 9, 0) == bytes([0xFE, ERR_MEMORY_OVERFLOW])
    assert image.xcp(ALLOC_DAQ, 0, 1, 0) == OK
    assert image.xcp(ALLOC_ODT, 0, 0, 0, 25) == bytes([0xFE, ERR_MEMORY_OVERFLOW])
    assert image.xcp(ALLOC_ODT, 0, 0, 0, 1) == OK
    assert image.xcp(ALLOC_ODT_ENTRY, 0, 0, 0, 0, 97) == bytes([0xFE, ERR_MEMORY_OVERFLOW])
    assert image.xcp(ALLOC_ODT_ENTRY, 0, 0, 0, 0, 1) == OK
    assert image.xcp(SET_DAQ_PTR, 0, 0, 0, 0, 0) == OK
    task = image.base + image.ffi.offsetof("hstv_ecu_t", "task")
    assert image.xcp(WRITE_DAQ, 0xFF, 4, 0, *u32(task)) == bytes([0xFE, ERR_ACCESS_DENIED])
    assert image.xcp(SET_DAQ_LIST_MODE, 0x10, 0, 0, 1, 0, 1, 0) == bytes([0xFE, ERR_OUT_OF_RANGE])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=8), max_size=60), st.integers(0, 2**32 - 1))
def test_any_command_stream_gets_well_formed_answers(commands: list[bytes], seed: int) -> None:
    """Generated frames, valid PIDs likely: each answer is FF... or FE + a code, at most 8
    bytes; the core beside it still steps and answers every sensor set."""
    image = Image()
    image.xcp(CONNECT, 0)
    pids = [0xFF, 0xFD, 0xF6, 0xF5, 0xF4, 0xF0, 0xEF, 0xD6, 0xD5, 0xD4, 0xD3, 0xE2, 0xE1, 0xE0,
            0xDE, 0xDD, 0xDA, 0xD9, 0xD7, 0xFB, 0xFA]  # fmt: skip
    for i, data in enumerate(commands):
        if data and (seed >> (i % 32)) & 1:
            data = bytes([pids[data[0] % len(pids)]]) + data[1:]
        answer = image.frame(XCP_CMD_ID, data)
        for ident, reply in answer:
            assert ident == XCP_RES_ID and 1 <= len(reply) <= 8
            assert reply[0] in (0xFF, 0xFE) or reply[0] < 24  # a response, an error, or a DTO
        if i % 7 == 0:
            frames = image.sensor_set()
            assert sum(ident != XCP_RES_ID for ident, _ in frames) == 1


class Twin:
    """The bare ECU task and the ECU image fed the same sensor frames every tick; the image
    has XCP connected and (``daq``) measuring, its master reading the page between sets."""

    def __init__(self, vehicle: str, daq: bool) -> None:
        config, cal = controller_on(load_vehicle(vehicle), "paper")
        self.py = Controller(config, cal)
        self.image = Image(vehicle)
        self.task = self.image.ffi.new("hstv_task_t *")
        self.image.lib.hstv_task_init(self.task, self.image.c_calibration, self.image.c_config)
        self.frame = self.image.ffi.new("hstv_frame_t *")
        self.image.xcp(CONNECT, 0)
        if daq:
            names = ["k_req_1_m", "pump_h", "mode"]
            _daq(self.image, [[(names[0], 4)], [(names[1], 4), (names[2], 1)]])
            self.image.xcp(START_STOP_SYNCH, 1)
        self.ticks = self.identical = 0

    def reset(self) -> None:
        self.py.reset()

    def step(self, m: Measurements, t: float) -> Command:
        bare, imaged = [], []
        for f in self.image.codec.encode_measurements(m, self.ticks & 0xF):
            data = bytes(f.data)
            if self.image.lib.hstv_task_rx(self.task, f.arbitration_id, data, 8, self.frame):
                bare.append(bytes(self.image.ffi.buffer(self.frame.data)))
            imaged += [d for i, d in self.image.frame(f.arbitration_id, data) if i != XCP_RES_ID]
        self.image.xcp(SHORT_UPLOAD, 4, 0, 0, *u32(self.image.address("cfg.proportional_gain")))
        self.image.xcp(GET_STATUS)
        assert imaged == bare, self.ticks
        self.identical += len(bare)
        self.ticks += 1
        return self.py.step(m, t)


@pytest.mark.parametrize("scenario", steerable())
def test_commands_are_bit_identical_to_the_bare_task_with_xcp_connected(scenario: str) -> None:
    idle, measuring = Twin("hstv-18t", daq=False), Twin("hstv-18t", daq=True)

    class Both:
        def reset(self) -> None:
            idle.reset()
            measuring.reset()

        def step(self, m: Measurements, t: float) -> Command:
            measuring.step(m, t)
            return idle.step(m, t)

    run_scenario(load_vehicle("hstv-18t"), Both(), load_scenario(scenario))
    assert idle.identical > 100 and measuring.identical == idle.identical


FUZZ = r"""
#include <stdio.h>
#include "hstv_calibration.h"
#include "hstv_can.h"
#include "hstv_xcp.h"

static uint32_t state = 2463534242u;
static uint32_t next(void)
{
    state ^= state << 13;
    state ^= state >> 17;
    state ^= state << 5;
    return state;
}

int main(void)
{
    static hstv_ecu_t e;
    static hstv_can_frame_t out[HSTV_ECU_MAX_OUT];
    static const uint8_t pids[] = {0xFF, 0xFD, 0xF6, 0xF5, 0xF4, 0xF0, 0xEF, 0xED, 0xD6, 0xD5,
                                   0xD4, 0xD3, 0xE2, 0xE1, 0xE0, 0xDE, 0xDD, 0xDA, 0xD9, 0xD7};
    static const uint32_t sensors[] = {HSTV_SIM_DRIVER_INPUT_FRAME_ID,
                                       HSTV_SIM_WHEEL_ENGINE_FRAME_ID, HSTV_SIM_GYRO_FRAME_ID};
    long i, frames = 0, answers = 0;
    hstv_ecu_init(&e, &HSTV_CALIBRATION, &HSTV_CONFIG, (uint32_t)(uintptr_t)&e);
    for (i = 0; i < 400000; i++) {
        uint8_t d[8];
        size_t len = next() % 9, k;
        uint32_t r = next(), id = (r & 3) == 3 ? sensors[(r >> 2) % 3] : HSTV_XCP_CMD_ID;
        for (k = 0; k < 8; k++) d[k] = (uint8_t)next();
        d[0] = (r & 16) ? pids[(r >> 5) % sizeof pids] : d[0];
        if (r & 1024) { /* an address in or near the image */
            uint32_t a = (uint32_t)(uintptr_t)&e + (next() % (sizeof e + 64)) - 32;
            for (k = 0; k < 4; k++) d[4 + k] = (uint8_t)(a >> (8 * k));
        }
        frames += hstv_ecu_rx(&e, id, d, len, out);
        if ((r & 0xFF) == 0) answers += hstv_ecu_10ms(&e, out);
    }
    printf("%ld %ld\n", frames, answers);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc with ASan and UBSan")
def test_random_frames_under_asan_and_ubsan(tmp_path: Path) -> None:
    """400 000 frames, command identifiers and addresses biased to the image: no read or
    write outside an object, no undefined behaviour (the sanitizers abort on the first)."""
    assert main(["firmware", "export", str(tmp_path)]) == 0
    (tmp_path / "fuzz.c").write_text(FUZZ)
    sources = ["fuzz.c", "hstv_xcp.c", "hstv_task.c", "hstv_controller.c", "hstv_can.c"]
    flags = ["-std=c99", "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    exe = tmp_path / "fuzz"
    cmd = ["gcc", *flags, "-I", str(tmp_path), *(str(tmp_path / s) for s in sources)]
    subprocess.run([*cmd, "-o", str(exe), "-lm"], check=True)
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "runtime error" not in run.stderr
    frames, _ = map(int, run.stdout.split())
    assert frames > 10000  # answers and DTOs did flow
