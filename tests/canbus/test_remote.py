"""Cross-process, as a bench engineer runs it: `hstv-hil bus serve` on loopback, the software
ECU in another process, `hstv-hil hil` in a third. Each waits on what the others have done
(a port that listens, an ECU that answers, simulated time in the record), never on the wall
clock alone."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.closedloop import run_scenario
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import VehicleParams
from hstv_hil.record.reader import read_recording
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import CommandOrigin

EXE = str(Path(sys.executable).parent / "hstv-hil")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop(proc: subprocess.Popen[bytes] | None) -> None:
    if proc is not None and proc.poll() is None:
        proc.terminate()
        proc.wait(20)


def serve(*extra: str) -> tuple[subprocess.Popen[bytes], str]:
    """`hstv-hil bus serve` and the URL it prints once it listens (token included)."""
    server = subprocess.Popen(
        [EXE, "bus", "serve", "--port", str(free_port()), *extra], stderr=subprocess.PIPE
    )
    assert server.stderr is not None
    line = server.stderr.readline().decode()
    match = re.search(r" at (wss?://\S+/): join", line)
    assert match, line
    return server, match.group(1)


@pytest.fixture(scope="module")
def bus_url() -> Iterator[str]:
    server, url = serve()
    try:
        yield url
    finally:
        stop(server)


def start_ecu(url: str, *extra: str) -> subprocess.Popen[bytes]:
    """The ECU process, once it is on the bus (its start line printed)."""
    ecu = subprocess.Popen(
        [EXE, "ecu", "--interface", "remote", "--channel", url, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert ecu.stderr is not None
    line = ecu.stderr.readline().decode()
    assert line.startswith("software ECU"), line
    return ecu


def hil(url: str, *extra: str) -> list[str]:
    return [EXE, "hil", "--interface", "remote", "--channel", url, *extra]


def test_lockstep_with_an_ecu_in_another_process(
    bus_url: str, vehicle: VehicleParams, tmp_path: Path
) -> None:
    """Every tick answered and recorded; the yaw rate as with the in-process controller (only
    the DBC's quantisation differs). --answer-timeout 10: a busy CI machine may hold the ECU
    process back for a while; lock-step then waits rather than counting a loss (and the
    latency limit is lifted)."""
    ecu = start_ecu(bus_url, "--no-timeout")
    mf4 = tmp_path / "hil.mf4"
    try:
        argv = ["step-steer-wheel", "--lockstep", "--json", "--answer-timeout", "10"]
        argv += ["--max-latency-ms", "1e6"]  # a busy host's latency is not this test's
        done = subprocess.run(
            hil(bus_url, *argv, "--record", str(mf4)), capture_output=True, timeout=300
        )
    finally:
        stop(ecu)
    assert done.returncode == 0, done.stderr.decode()
    out = json.loads(done.stdout)
    assert out["verdict"] == "PASS" and out["ticks"] == out["ticks_expected"] == 400
    assert out["link_down_ticks"] == 0 and out["stale_ticks"] == 0
    assert out["max_command_age_ticks"] == 0 and out["excess_commands"] == 0
    for key in ("checksum_errors", "counter_errors", "length_errors", "unknown_ids"):
        assert out[key] == 0
    rec = read_recording(mf4)
    assert rec.rows == 400 and np.all(rec.columns["command_source"] == CommandOrigin.ECU)
    ref = run_scenario(
        vehicle, Controller(*load_controller("paper")), load_scenario("step-steer-wheel")
    )
    wz_ref = ref.trajectory.states[1:, 2]
    wz = rec.columns["yaw_rate_rad_s"]
    assert np.max(np.abs(wz - wz_ref)) < 0.03 * np.max(np.abs(wz_ref))


def wait_for_simulated_time(csv: Path, t_s: float, proc: subprocess.Popen[bytes]) -> None:
    """Until the recording (flushed every 0.5 s) has reached simulated time ``t_s``."""
    while proc.poll() is None:
        lines = csv.read_text().splitlines() if csv.exists() else []
        rows = [line for line in lines if line[:1].isdigit()]
        if rows and float(rows[-1].split(",")[0]) >= t_s:
            return
        time.sleep(0.1)
    raise AssertionError("hil ended before reaching the time to kill the ECU")


def test_an_ecu_killed_for_two_seconds_in_lockstep(bus_url: str, tmp_path: Path) -> None:
    """The ECU is killed at simulated 3 s and started again 2 s later: the link goes down,
    the fallback (h = 0) is in the record's command_source, the record stays contiguous (no
    simulated time skipped), and the verdict fails (far more than 1 % of the ticks lost)."""
    csv, mf4 = tmp_path / "kill.csv", tmp_path / "kill.mf4"
    ecu = start_ecu(bus_url)
    argv = ["s-manoeuvre-steering", "--lockstep", "--json", "--record", str(csv)]
    run = subprocess.Popen(
        hil(bus_url, *argv, "--record", str(mf4)), stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        wait_for_simulated_time(csv, 3.0, run)
        ecu.kill()
        ecu.wait(20)
        time.sleep(2.0)
        ecu = start_ecu(bus_url)
        stdout, stderr = run.communicate(timeout=300)
    finally:
        stop(ecu)
        stop(run)
    assert run.returncode == 1, stderr.decode()
    out = json.loads(stdout)
    assert out["verdict"] == "FAIL" and out["ticks"] == 1600
    assert out["link_down_ticks"] >= 150  # 2 s and more at 100 Hz (real-time pacing)
    assert out["fallbacks"] >= 1
    assert "verdict: FAIL: link down" in stderr.decode()
    rec = read_recording(mf4)
    t = rec.columns["t_s"]
    assert rec.rows == 1600 and np.allclose(np.diff(t), 0.01)  # contiguous
    source = rec.columns["command_source"]
    fallback = source == CommandOrigin.FALLBACK
    assert np.count_nonzero(fallback) >= 150
    assert np.all(
        rec.columns["pump_h_cmd"][fallback & (rec.columns["command_age_ticks"] >= 3)] == 0
    )
    assert np.all(rec.columns["link_ok"][fallback] == 0)
    # before the kill the ECU commands; on a busy host an answer can come more than a tick
    # late and leave a tick to the fallback (counted as such): a few, never the block after
    before = source[t < 2.9] == CommandOrigin.ECU
    assert before.mean() >= 0.9 and np.count_nonzero(fallback[t < 2.9]) < 150


def test_a_50_ms_late_ecu_is_stale_and_falls_back(bus_url: str, tmp_path: Path) -> None:
    """Free-running against an ECU that holds every answer back 50 ms: commands are 5-6 ticks
    old, stale from 2, h = 0 from 3; an event says so and the verdict fails."""
    ecu = start_ecu(bus_url, "--answer-delay-ms", "50")
    csv = tmp_path / "late.csv"
    try:
        done = subprocess.run(
            hil(bus_url, "step-steer-wheel", "--record", str(csv)),
            capture_output=True,
            timeout=300,
        )
    finally:
        stop(ecu)
    out = done.stdout.decode()
    assert done.returncode == 1, done.stderr.decode()
    assert "link: ECU command" in out and "swashplate to 0" in out
    assert "verdict: FAIL: link down" in out
    rec = read_recording(csv)
    fallback = rec.columns["command_source"] == CommandOrigin.FALLBACK
    assert np.count_nonzero(fallback) > 300  # of 400
    assert np.nanmax(rec.columns["command_age_ticks"]) >= 3
    assert np.all(rec.columns["pump_h_cmd"][fallback] == 0)


def lockstep_run(url: str, *ecu_options: str) -> tuple[int, dict[str, object], str]:
    """`hil --lockstep --json` on step-steer-wheel against an ECU on its own (wall) clock."""
    ecu = start_ecu(url, *ecu_options)
    try:
        done = subprocess.run(
            hil(url, "step-steer-wheel", "--lockstep", "--json"), capture_output=True, timeout=300
        )
    finally:
        stop(ecu)
    return done.returncode, json.loads(done.stdout), done.stderr.decode()


def test_lockstep_keeps_an_ecu_that_drops_answers_fed(bus_url: str) -> None:
    """One answer in 50 lost: each such tick waits one period (10 ms, the ECU's 30 ms
    sensor timeout far off) and goes on with the held command, so the ECU never starves: no
    safe mode. The 8 lost answers are late ticks; a busy host may make more answers miss
    their period (late; a few even past the hold, link down: 9 ticks in a cold-cache CI run),
    so only lower bounds are exact here."""
    _, out, err = lockstep_run(bus_url, "--drop-every", "50")
    assert out["ecu_safe_mode_ticks"] == 0, err
    assert out["answer_timeouts"] >= 8 and out["late_ticks"] >= 8


def test_a_50_ms_late_ecu_fails_lockstep_with_the_reason(bus_url: str) -> None:
    """Each tick waits one period at most, so the answers come a few ticks late; the
    verdict names the answer latency too: p99 ~50 ms against the 10 ms limit."""
    code, out, _ = lockstep_run(bus_url, "--answer-delay-ms", "50")
    assert code == 1 and out["verdict"] == "FAIL"
    line = str(out["verdict_line"])
    assert line.startswith("FAIL: ") and "answer latency p99" in line.split(";")[0]
    assert float(out["answer_latency_ms_p50"]) >= 45.0  # type: ignore[arg-type]


def test_an_ecu_at_ten_times_the_rate_fails(bus_url: str) -> None:
    code, out, _ = lockstep_run(bus_url, "--answers-per-set", "10")
    # excess among the figures over their limits (a busy host may add late answers to them)
    over = str(out["verdict_line"]).split(";")[0]
    match = re.search(r"excess commands ([\d.]+) % \(limit 1 %\)", over)
    assert code == 1 and over.startswith("FAIL") and match and float(match.group(1)) > 100


def test_no_ecu_at_all_fails_with_a_one_line_verdict(bus_url: str) -> None:
    done = subprocess.run(
        hil(bus_url, "step-steer-wheel", "--lockstep"), capture_output=True, timeout=300
    )
    assert done.returncode == 1
    verdicts = [line for line in done.stdout.decode().splitlines() if "verdict" in line]
    assert verdicts == [
        "verdict: FAIL: no ECU answered (400 ticks, 0 frames received, no valid ECU_Command "
        "answering a sensor set)"
    ]


def test_hil_needs_an_interface_another_process_can_join(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from hstv_hil.cli import main

    assert main(["hil", "step-steer-wheel"]) == 2
    assert "hil needs the bus the ECU is on" in capsys.readouterr().err
    assert main(["hil", "step-steer-wheel", "--interface", "virtual"]) == 2
    assert "no other process can join it" in capsys.readouterr().err


def test_probe_reports_an_answering_ecu_and_names_a_silent_bus(bus_url: str) -> None:
    """`hil --probe` before a full run: with the ECU on the bus, its answers timed and the
    verdict PASS; without one, exit 1 and what to check. The verdict needs the answers in
    time, which a loaded machine may miss: the test asserts the report, the exit code only
    where the answers were in."""
    silent = subprocess.run(hil(bus_url, "--probe"), capture_output=True, text=True, timeout=60)
    assert silent.returncode == 1 and "no ECU answered in 2 s" in silent.stdout
    assert "bitrate (500000 bit/s on both ends)" in silent.stdout
    ecu = start_ecu(bus_url, "--sil")
    try:
        done = subprocess.run(hil(bus_url, "--probe"), capture_output=True, text=True, timeout=60)
    finally:
        stop(ecu)
    head, timing, verdict = done.stdout.strip().splitlines()
    assert head.startswith("ECU answered after") and "answers to 100 sets in 1 s" in head
    assert re.search(r"latency p50 [\d.]+ / p99 [\d.]+ / max [\d.]+ ms", timing)
    assert re.search(r"the ECU says mode \w+, fault \w+$", timing)  # safe mode if starved
    assert done.returncode == (0 if verdict.startswith("PASS") else 1), done.stdout
