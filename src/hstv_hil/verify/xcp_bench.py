"""XCP's figures for ``hstv-hil bench``: what the slave costs the ECU per step, timed in C
(``hstv_bench_frames``: the same sensor frames through the bare task and through the ECU
image, connected and idle or with a 12-measurement DAQ list running), and a lock-step SIL run
of 60 s simulated with that DAQ list: samples lost and repeated, steps from a write to its
effect, XCP's share of the bus."""

from __future__ import annotations

import math
import statistics
import tempfile
import threading
from pathlib import Path

import can

from hstv_hil.canbus.codec import Codec
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.firmware import a2l
from hstv_hil.firmware.sil import SilEcuNode
from hstv_hil.realtime.links import open_link
from hstv_hil.signals import Measurements
from hstv_hil.xcp.a2l import Description, read
from hstv_hil.xcp.master import XcpMaster

TWELVE = (
    "k_req_1_m", "k_cmd_1_m", "factor", "correction", "dw_req_rad_s", "dw_meas_rad_s",
    "p_term_rad_s", "integral_rad_s", "pump_h", "steering_angle_deg", "mode", "fault",
)  # fmt: skip
DAQ_TICKS = 6000  # 60 s
STEPS_TIMED, ROUNDS = 1000, 31


def turning(tick: int) -> Measurements:
    """A turn whose wheel sweeps slowly: every internal moves."""
    s = math.sin(tick / 300.0)
    return Measurements(
        steering_angle_deg=30.0 * s,
        gear="3",
        accelerator=0.5,
        wheel_left_rad_s=20.0,
        wheel_right_rad_s=20.0 + 2.0 * s,
        engine_rad_s=200.0,
        yaw_rate_rad_s=0.05,
    )


def _frames(ticks: int) -> tuple[list[int], bytes]:
    codec, ids, data = Codec(), [], bytearray()
    for tick in range(ticks):
        for f in codec.encode_measurements(turning(tick), tick & 0xF):
            ids.append(f.arbitration_id)
            data += bytes(f.data)
    return ids, bytes(data)


def _slave_cost(description: Description) -> dict[str, float]:
    """Per step (3 frames), the median over rounds of the paired difference to the bare task."""
    config, cal = load_controller("paper")
    channel = "hstv-xcp-bench"
    node = SilEcuNode(can.Bus(interface="virtual", channel=channel), config, cal,
                      simulated_clock=True)  # fmt: skip
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    idle_node = SilEcuNode(can.Bus(interface="virtual", channel=channel + "-idle"), config, cal)
    idle_node.lib.hstv_ecu_rx(idle_node._ecu, idle_node.lib.HSTV_XCP_CMD_ID, b"\xff\x00", 2,
                              idle_node._out)  # fmt: skip  # CONNECT
    master = XcpMaster(description, can.Bus(interface="virtual", channel=channel))
    ids_list, data = _frames(STEPS_TIMED)
    ffi, lib = node.ffi, node.lib
    ids = ffi.new("uint32_t[]", ids_list)
    n = len(ids_list)
    bare, idle, daq = [], [], []
    try:
        master.connect()
        master.start_daq(list(TWELVE))
        with node.held() as image:
            for _ in range(ROUNDS):
                b = lib.hstv_bench_frames(image, ids, data, n, 1)
                d = lib.hstv_bench_frames(image, ids, data, n, 0)
                i = lib.hstv_bench_frames(idle_node._ecu, ids, data, n, 0)
                bare.append(b / STEPS_TIMED / 1000.0)
                daq.append((d - b) / STEPS_TIMED / 1000.0)
                idle.append((i - b) / STEPS_TIMED / 1000.0)
    finally:
        master.close()
        node.stop()
        thread.join()
        node.bus.shutdown()
        idle_node.bus.shutdown()
    return {
        "ecu_task_step_us_median": round(statistics.median(bare), 3),
        "xcp_slave_idle_step_us_median": round(statistics.median(idle), 3),
        "xcp_slave_step_us_median": round(statistics.median(daq), 3),
    }


def _daq_run(description: Description) -> dict[str, float | int]:
    link = open_link("sil", Controller(*load_controller("paper")), lockstep=True)
    assert link.bus is not None
    try:
        with XcpMaster(description, can.Bus(interface="virtual", channel=link.bus.channel)) as x:
            x.start_daq(list(TWELVE))
            write_at = DAQ_TICKS // 2
            (k_max,) = x.read("cfg.k_max_1_m")
            held = turning(write_at)  # the wheel held around the write: k_req = u * k_max
            for tick in range(DAQ_TICKS):
                if tick == write_at:
                    x.write("cfg.k_max_1_m", [k_max / 2])
                m = held if write_at - 5 <= tick < write_at + 5 else turning(tick)
                link.source.step(m, tick * 0.01)
            x.stop_daq()
            samples = x.samples()
            for _ in range(50):  # the last frames in flight
                more = x.samples()
                if not more.rows:
                    break
                samples.extend(more)
        # the steps until the write shows: 1 = the very next step (tick ``write_at``); the
        # wheel is held from 5 ticks before, so only the write changes k_req there
        k_req, ticks = samples.column("k_req_1_m"), [e - 1 for e in samples.events]
        effect = next(
            (ticks[i] - write_at + 1 for i in range(1, len(k_req))
             if ticks[i - 1] >= write_at - 4 and k_req[i] != k_req[i - 1]),
            -1,
        )  # fmt: skip
        ecu = link.stats()["software_ecu"]
    finally:
        link.close()
    return {
        "xcp_daq_measurements": len(TWELVE),
        "xcp_daq_seconds": DAQ_TICKS * 0.01,
        "xcp_daq_samples": len(samples.rows),
        "xcp_daq_lost": samples.lost + (DAQ_TICKS - len(samples.rows)),
        "xcp_daq_duplicated": samples.duplicated,
        "xcp_write_to_effect_steps": effect,
        "xcp_bus_load_pct": float(ecu["xcp_bus_load_pct"] or 0.0),
        "command_link_bus_load_pct": float(ecu["bus_load_pct"] or 0.0),
    }


def bench_xcp() -> dict[str, float | int]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hstv.a2l"
        a2l.write(path, load_controller("paper")[1], "bench")
        description = read(path)
        return {**_slave_cost(description), **_daq_run(description)}
