"""XCP across processes, as on a bench: `hstv-hil bus serve`, the C ECU (`ecu --sil`) in a
second process, `hstv-hil hil` driving in a third, and an XCP master: docs/examples/
pyxcp_client.py (pyxcp and pya2ldb alone), or hil's own `--xcp-measure` into its MF4. Each
waits on samples or simulated time, never on the wall clock alone."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.control.controller import load_controller
from tests.canbus.test_remote import bus_url, hil, start_ecu, stop  # noqa: F401

CLIENT = Path(__file__).resolve().parents[2] / "docs" / "examples" / "pyxcp_client.py"
LOCKSTEP = ["--lockstep", "--answer-timeout", "10", "--max-latency-ms", "1e6"]


@pytest.fixture(scope="module")
def a2l_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("a2l") / "hstv.a2l"
    assert main(["firmware", "a2l", str(path)]) == 0
    return path


def deflection(alpha_deg: np.ndarray) -> np.ndarray:
    law = load_controller("paper")[0].law
    beyond = np.abs(alpha_deg) - law.dead_zone_deg
    return np.sign(alpha_deg) * np.clip(beyond / (law.alpha_max_deg - law.dead_zone_deg), 0, 1)


def test_pyxcp_alone_reads_runs_daq_and_writes_a_gain_the_samples_show(
    bus_url: str,  # noqa: F811
    a2l_file: Path,
    tmp_path: Path,
) -> None:
    assert not re.search(r"^\s*(from|import) hstv_hil", CLIENT.read_text(), re.M)  # no project code
    ecu = start_ecu(bus_url, "--sil", "--no-timeout")
    out = tmp_path / "client.json"
    client = subprocess.Popen(
        [sys.executable, str(CLIENT), str(a2l_file), bus_url, str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path,
    )  # fmt: skip
    drive = None
    try:
        assert client.stdout is not None
        lines = iter(client.stdout.readline, b"")  # pya2ldb logs there too
        ready = any(line.startswith(b"DAQ running") for line in lines)  # then the drive starts
        assert ready, client.communicate()[1].decode()[-3000:]
        drive = subprocess.Popen(hil(bus_url, "step-steer-wheel", *LOCKSTEP, "--json"),
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
        _, err = client.communicate(timeout=300)
        assert client.returncode == 0, err.decode()[-3000:]
        stdout, _ = drive.communicate(timeout=300)
    finally:
        stop(drive)
        stop(client)
        stop(ecu)
    result = json.loads(out.read_text())
    assert not result["hstv_hil_imported"]
    assert result["gain_before"] == load_controller("paper")[0].law.k_max_1_m
    assert result["gain_after"] == result["gain_before"] / 2
    assert isinstance(result["steps_at_connect"], int)  # a measurement polled (UPLOAD)
    samples, split = result["samples"], result["written_after_sample"]
    events = [s["event"] for s in samples]
    assert np.all(np.diff(events) == 1)  # none lost, none repeated
    steady = [s for s in samples if s["steering_angle_deg"] > 19.9]
    before = [s["k_req_1_m"] for s in samples[:split] if s in steady]
    after = [s["k_req_1_m"] for s in samples[split + 2 :] if s in steady]  # past the write
    assert len(before) >= 50 and len(after) >= 48
    assert np.allclose(after, np.median(before) / 2, rtol=1e-6)
    assert json.loads(stdout)["verdict"] == "PASS"  # the drive itself unharmed


def test_hil_xcp_measure_puts_daq_and_the_write_into_its_mf4(
    bus_url: str,  # noqa: F811
    a2l_file: Path,
    tmp_path: Path,
) -> None:
    from asammdf import MDF

    names = "k_req_1_m,k_cmd_1_m,factor,pump_h,dw_req_rad_s,dw_meas_rad_s,steering_angle_deg,mode"
    ecu = start_ecu(bus_url, "--sil", "--no-timeout")
    mf4 = tmp_path / "run.mf4"
    argv = ["step-steer-wheel", *LOCKSTEP, "--json", "--record", str(mf4)]
    argv += ["--xcp-a2l", str(a2l_file), "--xcp-measure", names]
    argv += ["--xcp-set", "cfg.k_max_1_m=0.05@2.5"]
    try:
        done = subprocess.run(hil(bus_url, *argv), capture_output=True, timeout=300)
    finally:
        stop(ecu)
    assert done.returncode == 0, done.stderr.decode()[-3000:]
    out = json.loads(done.stdout)
    xcp = out["xcp"]
    assert xcp["samples"] == out["ticks"] == 400 and xcp["lost"] == xcp["duplicated"] == 0
    (write,) = xcp["writes"]
    assert write["write"] == "cfg.k_max_1_m = 0.05" and 2.5 <= write["t_s"] < 2.6
    assert any(e["kind"] == "xcp" for e in out["events"])
    with MDF(mf4) as mdf:
        comments = [g.channel_group.comment for g in mdf.groups]
        assert "XCP DAQ" in comments and "XCP writes" in comments
        daq, plant = comments.index("XCP DAQ"), 0
        ecu_steer = mdf.get("steering_angle_deg", group=daq)
        sim_steer = mdf.get("steering_angle_deg", group=plant)
        # one time base: each sample on its own tick's row, the value the ECU received
        assert np.array_equal(ecu_steer.timestamps, sim_steer.timestamps)
        assert np.max(np.abs(ecu_steer.samples - sim_steer.samples)) < 0.06
        k_req = mdf.get("k_req_1_m", group=daq)
        plant_k = mdf.get("curvature_req_1_m", group=plant)  # ECU_Command.CurvatureReq
        w = mdf.get("xcp_write")
        assert list(w.samples) == [b"cfg.k_max_1_m = 0.05"] and math.isclose(
            w.timestamps[0], write["t_s"]
        )
    t = k_req.timestamps
    u = deflection(ecu_steer.samples)
    steady = u > 0.99 * u.max()
    before = steady & (t < write["t_s"] - 0.05)
    after = steady & (t > write["t_s"] + 0.05)
    assert before.sum() > 50 and after.sum() > 50
    assert np.allclose(k_req.samples[before] / u[before], 0.1, rtol=1e-5)
    assert np.allclose(k_req.samples[after] / u[after], 0.05, rtol=1e-5)
    # the simulator's own record shows it too: the ECU's curvature request halves
    assert np.allclose(plant_k.samples[after], k_req.samples[after], atol=1e-4)


def test_the_xcp_cases_on_the_can_link_and_the_ecu_left_as_found(
    bus_url: str,  # noqa: F811
    a2l_file: Path,
) -> None:
    """`test --controller can --xcp-a2l`: the XCP cases pass against the C ECU in another
    process, and the gain they wrote is back to its value afterwards (the ECU outlives
    them); without the A2L they are skipped, not passed."""
    ecu = start_ecu(bus_url, "--sil", "--no-timeout")
    base = [main_exe(), "test", "ecu-acceptance", "--controller", "can", "--json"]
    base += ["--interface", "remote", "--channel", bus_url, "--case", "xcp-*"]
    try:
        done = subprocess.run([*base, "--xcp-a2l", str(a2l_file)], capture_output=True,
                              timeout=300)  # fmt: skip
        skipped = subprocess.run(base, capture_output=True, timeout=300)
        after = subprocess.run(
            [main_exe(), "xcp", "get", "cfg.k_max_1_m", "--a2l", str(a2l_file), "--json",
             "--interface", "remote", "--channel", bus_url],
            capture_output=True, timeout=60,
        )  # fmt: skip
    finally:
        stop(ecu)
    assert done.returncode == 0, done.stdout.decode()[-3000:] + done.stderr.decode()[-2000:]
    verdicts = {c["name"]: c["verdict"] for c in json.loads(done.stdout)["results"]}
    assert verdicts and set(verdicts.values()) == {"pass"}
    assert {c["verdict"] for c in json.loads(skipped.stdout)["results"]} == {"skip"}
    assert json.loads(after.stdout) == {"cfg.k_max_1_m": [0.1]}


def main_exe() -> str:
    from tests.canbus.test_remote import EXE

    return EXE
