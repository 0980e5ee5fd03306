"""The master (pyxcp underneath) against the C ECU on a lock-step SIL link in this process:
60 s of DAQ of 12 measurements on the step event, none lost or repeated; a written gain in
effect at the next step; the `xcp` commands; an ECU without XCP refused in one line. Time is
the link's ticks, stepped here: nothing waits on the wall clock but a reply."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path

import can
import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.realtime.links import Link, open_link
from hstv_hil.verify.xcp_bench import TWELVE, turning
from hstv_hil.xcp.a2l import Description, read
from hstv_hil.xcp.master import XcpMaster

# the bench's DAQ list and drive: the suite checks what the bench measures
measurements = turning


@pytest.fixture(scope="module")
def a2l_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("a2l") / "hstv.a2l"
    assert main(["firmware", "a2l", str(path)]) == 0
    return path


@pytest.fixture
def sil() -> Iterator[Link]:
    config, cal = load_controller("paper")
    link = open_link("sil", Controller(config, cal), lockstep=True)
    yield link
    link.close()


def master_on(link: Link, description: Description) -> XcpMaster:
    assert link.bus is not None
    return XcpMaster(description, can.Bus(interface="virtual", channel=link.bus.channel))


def test_sixty_seconds_of_daq_lose_and_repeat_no_sample(sil: Link, a2l_file: Path) -> None:
    description = read(a2l_file)
    with master_on(sil, description) as x:
        sampled = x.start_daq(TWELVE)
        assert set(TWELVE) <= set(sampled)
        for tick in range(6000):  # 60 s of simulated time, one step each
            sil.source.step(measurements(tick), tick * 0.01)
        x.stop_daq()
        samples = x.samples()
        while len(samples.rows) < 6000:  # the last frames still on their way
            more = x.samples()
            samples.extend(more)
            if not more.rows:
                break
    assert (len(samples.rows), samples.lost, samples.duplicated) == (6000, 0, 0)
    assert samples.events == list(range(1, 6001))
    steering = np.array(samples.column("steering_angle_deg"))
    sent = np.array([measurements(t).steering_angle_deg for t in range(6000)])
    assert np.max(np.abs(steering - sent)) < 0.06  # the DBC's 0.1 deg, in float32
    stats = sil.stats()["software_ecu"]
    assert stats["xcp_frames"] > 6000 and 0 < stats["xcp_bus_load_pct"] < 100


def test_a_written_gain_is_in_effect_at_the_next_step(sil: Link, a2l_file: Path) -> None:
    """k_req = u * k_max: half k_max halves k_req from the step after the write on."""
    description = read(a2l_file)
    with master_on(sil, description) as x:
        x.start_daq(["k_req_1_m"])
        m = measurements(300)
        for tick in range(50):
            sil.source.step(m, tick * 0.01)
        (k_max,) = x.read("cfg.k_max_1_m")
        x.write("cfg.k_max_1_m", [k_max / 2])
        assert x.read("cfg.k_max_1_m") == (k_max / 2,)
        for tick in range(50, 100):
            sil.source.step(m, tick * 0.01)
        x.stop_daq()
        samples = x.samples()
    k_req = samples.column("k_req_1_m")
    changed = [i for i in range(1, len(k_req)) if k_req[i] != k_req[i - 1]]
    assert changed == [50]  # sample 50 is the step of tick 50: the first after the write
    assert k_req[50] == pytest.approx(k_req[49] / 2, rel=1e-6)


def test_measurements_cannot_be_written_and_read_only_ones_neither(
    sil: Link, a2l_file: Path
) -> None:
    with master_on(sil, read(a2l_file)) as x:
        with pytest.raises(ConfigError, match="a measurement"):
            x.write("pump_h", [0.5])
        with pytest.raises(ConfigError, match="READ_ONLY"):
            x.write("cal.forward_gears", [7])
        with pytest.raises(ConfigError, match="outside its limits"):
            x.write("cfg.law", [9])
        with pytest.raises(ConfigError, match="did you mean"):
            x.read("k_max")


def test_an_ecu_without_xcp_is_refused_in_one_line(a2l_file: Path) -> None:
    config, cal = load_controller("paper")
    link = open_link("virtual-ecu", Controller(config, cal), lockstep=True)  # the Python ECU
    try:
        with pytest.raises(ConfigError) as refused:
            master_on(link, read(a2l_file)).connect()
        assert link.ecu is not None
        stats = link.ecu.stats  # seen, apart from the sensor frames, never an unknown id
        assert stats.received == 0 and stats.xcp.frames >= 1
        assert stats.rx.xcp >= 1 and stats.rx.unknown_id == 0
    finally:
        link.close()
    assert "no answer" in str(refused.value) and "\n" not in str(refused.value)


def _stepping(link: Link, stop: threading.Event) -> threading.Thread:
    def run() -> None:
        tick = 0
        while not stop.is_set():
            link.source.step(measurements(tick), tick * 0.01)
            tick += 1

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_the_xcp_commands(
    sil: Link, a2l_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from asammdf import MDF

    assert sil.bus is not None
    bus = ["--interface", "virtual", "--channel", sil.bus.channel, "--a2l", str(a2l_file)]
    assert main(["xcp", "connect", *bus, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["id"] == "hstv" and info["max_cto"] == 8 and info["master_block_mode"]
    assert main(["xcp", "set", *bus, "cfg.proportional_gain=0.25"]) == 0
    assert "-> 0.25" in capsys.readouterr().out
    assert main(["xcp", "get", *bus, "cfg.proportional_gain", "cfg.law", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"cfg.proportional_gain": [0.25], "cfg.law": [0]}
    stop = threading.Event()
    thread = _stepping(sil, stop)
    try:
        record = tmp_path / "daq.mf4"
        argv = ["xcp", "measure", *bus, "--signals", "pump_h,mode", "--seconds", "1"]
        assert main([*argv, "--record", str(record), "--json"]) == 0
    finally:
        stop.set()
        thread.join()
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples"] > 10 and summary["lost"] == summary["duplicated"] == 0
    with MDF(record) as mdf:
        pump = mdf.get("pump_h")
        assert len(pump.samples) == summary["samples"] and pump.unit == "-"
        assert np.allclose(np.diff(pump.timestamps), 0.01)
    assert main(["xcp", "get", *bus, "nothing"]) == 2
    assert main(["xcp", "set", *bus, "cfg.law"]) == 2
