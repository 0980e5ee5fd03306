"""Cross-process: the software ECU in another process, reached through python-can-remote on
127.0.0.1 (the way a bus on another PC is reached)."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.closedloop import run_scenario
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import VehicleParams
from hstv_hil.record.reader import read_recording
from hstv_hil.scenarios.timetable import load_scenario


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(port: int, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port}")


def test_software_ecu_in_another_process_over_can_remote(
    vehicle: VehicleParams, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = free_port()
    url = f"ws://127.0.0.1:{port}/"
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "can_remote",
            "-i",
            "virtual",
            "-c",
            "hstv",
            "-H",
            "127.0.0.1",
            "-p",
            str(port),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    exe = Path(sys.executable).parent / "hstv-hil"
    ecu = None
    try:
        wait_for_port(port)
        ecu = subprocess.Popen(
            [str(exe), "ecu", "--interface", "remote", "--channel", url, "--no-timeout"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        time.sleep(3.0)  # the ECU process connects
        assert ecu.poll() is None, ecu.stderr.read() if ecu.stderr else ""
        mf4 = tmp_path / "hil.mf4"
        argv = [
            "hil",
            "step-steer-wheel",
            "--interface",
            "remote",
            "--channel",
            url,
            "--lockstep",
            "--record",
            str(mf4),
        ]
        assert main(argv) == 0
        out = capsys.readouterr().out
        assert "missing 0" in out and "timeouts 0" in out
    finally:
        for proc in (ecu, server):
            if proc is not None:
                proc.terminate()
                proc.wait(10)
    rec = read_recording(mf4)
    ref = run_scenario(
        vehicle, Controller(*load_controller("paper")), load_scenario("step-steer-wheel")
    )
    wz_ref = ref.trajectory.states[1:, 2]
    wz = rec.columns["yaw_rate_rad_s"]
    assert wz.shape == wz_ref.shape
    assert np.max(np.abs(wz - wz_ref)) < 0.03 * np.max(np.abs(wz_ref))
