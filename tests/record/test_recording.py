"""Recordings: MF4 and CSV written as the run goes, readable at any moment, even after a kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest
from asammdf import MDF

from hstv_hil.config import ConfigError
from hstv_hil.record import ChannelSpec, open_writer
from hstv_hil.record.reader import read_recording

CHANNELS = (
    ChannelSpec("t_s", "s", "time"),
    ChannelSpec("vx_m_s", "m/s", "longitudinal speed"),
    ChannelSpec("mode", "", "FSM mode"),
)
META = {"description": "unit test", "version": "9.9", "config": '{"a": 1, "b": "<x&y> \\"q\\""}'}


def rows(n: int, start: int = 0) -> np.ndarray:
    k = np.arange(start, start + n)
    return np.column_stack([(k + 1) * 0.01, np.sin(k / 10.0), k % 4])


@pytest.mark.parametrize("suffix", [".mf4", ".csv"])
def test_round_trip_with_units_comments_and_metadata(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"run{suffix}"
    w = open_writer(path, CHANNELS, META)
    w.append(rows(150))
    w.flush()
    w.append(rows(50, 150))
    w.close()
    rec = read_recording(path)
    assert rec.rows == 200
    exact = suffix == ".mf4"  # float64 records; the CSV keeps 9 significant digits
    np.testing.assert_allclose(rec.columns["vx_m_s"], rows(200)[:, 1], rtol=0 if exact else 1e-8)
    np.testing.assert_allclose(rec.columns["t_s"], rows(200)[:, 0], rtol=1e-12)
    assert rec.metadata["description"] == "unit test" and rec.metadata["version"] == "9.9"
    if suffix == ".mf4":
        assert rec.metadata["config"] == META["config"]  # XML-escaped and back
        assert rec.units["vx_m_s"] == "m/s"
        with MDF(path) as mdf:
            assert mdf.get("vx_m_s").comment == "longitudinal speed"


def test_mf4_holds_exactly_the_flushed_rows_whatever_follows(tmp_path: Path) -> None:
    """Rows appended but not flushed, and a torn half record at the end of the file (what a
    kill in mid-write leaves), are not part of the file; everything flushed is."""
    path = tmp_path / "torn.mf4"
    w = open_writer(path, CHANNELS, META)
    w.append(rows(100))
    w.flush()
    w.append(rows(7, 100))  # queued, never flushed
    with path.open("ab") as raw:
        raw.write(b"\x55" * 13)  # a partial record after the declared data
    with MDF(path) as mdf:
        t = mdf.get("vx_m_s").timestamps
    np.testing.assert_allclose(t, rows(100)[:, 0])


def test_unknown_recording_format_is_one_clear_error(tmp_path: Path) -> None:

    with pytest.raises(ConfigError, match=r"run\.txt: unknown recording format '\.txt'"):
        open_writer(tmp_path / "run.txt", CHANNELS, META)


def _run_child(tmp_path: Path, *extra: str) -> subprocess.Popen[bytes]:
    exe = Path(sys.executable).parent / "hstv-hil"
    cmd = [str(exe), "run", "gear-change-steering", "--realtime", *extra]
    return subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _flushed_time(path: Path) -> float:
    """The last tick time in the file now (0 if none yet, or while the child has created the
    file but not yet written its header: polling must not race the child's first write)."""
    if not path.exists() or path.stat().st_size < 64:
        return 0.0
    try:
        t = read_recording(path).columns.get("t_s")  # silences a half-read file's __del__
    except ConfigError:
        return 0.0
    return float(t[-1]) if t is not None and len(t) else 0.0


def test_a_recording_killed_mid_run_opens_with_every_tick_up_to_the_last_flush(
    tmp_path: Path,
) -> None:
    mf4, csv = tmp_path / "run.mf4", tmp_path / "run.csv"
    child = _run_child(tmp_path, "--record", str(mf4), "--record", str(csv))
    try:
        deadline = time.monotonic() + 60
        while _flushed_time(mf4) < 1.5:  # compile, load, then about 1.5 s of real time
            assert child.poll() is None, child.stderr.read() if child.stderr else ""
            assert time.monotonic() < deadline
            time.sleep(0.1)
        seen = _flushed_time(mf4)
        seen_at = time.monotonic()
        time.sleep(0.7)
        child.send_signal(signal.SIGKILL)
        killed_at = time.monotonic()
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    with MDF(mf4) as mdf:
        vx = mdf.get("vx_m_s")
        t = vx.timestamps
    n = len(t)
    np.testing.assert_allclose(t, np.arange(1, n + 1) * 0.01, atol=1e-9)  # every tick, no gap
    assert t[-1] >= seen  # nothing that had been flushed is lost
    sim_at_kill = seen + (killed_at - seen_at)  # real time: 1 s simulated per wall second
    assert t[-1] >= sim_at_kill - 1.0  # at most the last second is lost
    assert np.all(np.isfinite(vx.samples))
    csv_rec = read_recording(csv)
    assert csv_rec.rows >= n - 60  # the CSV is flushed on the same beat
    np.testing.assert_allclose(csv_rec.columns["t_s"], np.arange(1, csv_rec.rows + 1) * 0.01)


@pytest.mark.skipif(os.name != "posix", reason="signal delivery")
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_or_sigterm_stops_cleanly_and_keeps_the_record(
    tmp_path: Path, signum: int, code: int
) -> None:
    """Ctrl-C and a service manager's SIGTERM end a run the same way: the summary printed,
    the files closed (the bus log too), the exit code saying which signal."""
    mf4, blf = tmp_path / "run.mf4", tmp_path / "bus.blf"
    child = _run_child(
        tmp_path, "--record", str(mf4), "--controller", "virtual-ecu", "--log", str(blf)
    )
    deadline = time.monotonic() + 60
    while _flushed_time(mf4) < 0.5:
        assert child.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    child.send_signal(signum)
    out, err = child.communicate(timeout=20)
    assert child.returncode == code, err.decode()
    name = signal.Signals(signum).name
    assert f"stopped by {name}".encode() in out and b"Traceback" not in err
    assert b"verdict: PASS" in out
    frames = list(can.BLFReader(str(blf)))
    assert len(frames) >= 4 * 50 - 1
    rec = read_recording(mf4)
    assert rec.rows >= 50
    assert rec.metadata["pacing_mode"] == "real-time"
    assert '"name": "gear-change-steering"' in rec.metadata["scenario"]


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("torn.mf4", b"MDF     4.10    ", "not a readable MF4 file"),
        ("picture.mf4", b"\x89PNG\r\n\x1a\n" + bytes(200), "not an MF4 file"),
        ("empty.mf4", b"", "not an MF4 file"),
        ("empty.csv", b"", "not a CSV recording (no header line"),
    ],
)
def test_replay_of_a_broken_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: bytes, message: str
) -> None:
    from hstv_hil.cli import main

    path = tmp_path / name
    path.write_bytes(content)
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and "Exception ignored" not in err
    assert len(err.strip().splitlines()) == 1
