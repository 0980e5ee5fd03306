"""The C build: the export compiles with the strict flags and its generated calibration header
holds exactly the structs the SIL runs with; the C ECU task behind the virtual bus gives the
same run, tick for tick, as the Python software ECU; without a compiler, one line."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.config import ConfigError
from hstv_hil.firmware import build
from hstv_hil.realtime.telemetry import WALL_CLOCK_CHANNELS
from hstv_hil.record.reader import read_recording

try:
    CC = build.compiler()
    build.load()
except ConfigError as exc:
    pytest.skip(f"skipped: no C compiler ({exc})", allow_module_level=True)

CHECK = """\
#include <stdio.h>
#include "hstv_calibration.h"
int main(void) {
    fwrite(&HSTV_CALIBRATION, sizeof HSTV_CALIBRATION, 1, stdout);
    fwrite(&HSTV_CONFIG, sizeof HSTV_CONFIG, 1, stdout);
    return 0;
}
"""


@pytest.mark.parametrize(
    ("vehicle", "controller"), [("hstv-18t", "paper"), ("hstv-32t", "curvature-feedback")]
)
def test_the_export_builds_strict_and_carries_the_simulators_calibration(
    vehicle: str, controller: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hstv_hil.closedloop import controller_on
    from hstv_hil.firmware.sil import SilController
    from hstv_hil.model.params import load_vehicle

    out = tmp_path / "ecu"
    argv = ["firmware", "export", str(out), "--vehicle", vehicle]
    assert main([*argv, "--controller-config", controller]) == 0
    for source in sorted(out.glob("*.c")):  # the sample task included
        cmd = [CC, *build.STRICT_FLAGS, "-c", str(source), "-o", str(tmp_path / "x.o")]
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=out)
        assert done.returncode == 0, (source.name, done.stderr)
    (out / "check.c").write_text(CHECK)
    exe = tmp_path / "check"
    subprocess.run([CC, "-std=c99", str(out / "check.c"), "-o", str(exe)], check=True, cwd=out)
    header_bytes = subprocess.run([str(exe)], capture_output=True, check=True).stdout
    sil = SilController(*controller_on(load_vehicle(vehicle), controller))
    ffi = sil.ffi
    assert header_bytes == bytes(ffi.buffer(sil.c_calibration)) + bytes(ffi.buffer(sil.c_config))


@pytest.mark.parametrize(
    ("scenario", "vehicle", "inject"),
    [
        ("pivot-turn-steering", "hstv-32t", ["stuck_sensor:sensor=wheel_left,start_s=6"]),
        (
            "step-steer-wheel",
            "hstv-18t",
            [
                "corrupt:message=SIM_WheelEngine,what=checksum,start_s=1.5,end_s=1.52",
                "corrupt:message=SIM_Gyro,what=length,start_s=2,end_s=2.02",
                "freeze:message=SIM_DriverInput,start_s=2.5,end_s=2.52",
                "dead_sensor:sensor=engine,start_s=3",
            ],
        ),
    ],
)
def test_the_c_ecu_task_behind_the_bus_matches_the_python_ecu(
    scenario: str,
    vehicle: str,
    inject: list[str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Lock-step over the virtual bus: the C side decodes the frames (cantools' generated
    codec), checks them, runs the core and encodes the answer; every recorded channel equals
    the Python software ECU's run (wall-clock channels aside), through `run` and its
    recording: a pivot turn on the other vehicle with a stuck wheel sensor, and frames with a
    wrong checksum, a wrong length and a frozen counter, then a dead engine signal (every
    case of the acceptance suite is compared too: tests/verify/test_acceptance.py)."""
    runs = {}
    faults = [arg for rule in inject for arg in ("--inject", rule)]
    for link in ("sil", "virtual-ecu"):
        csv = tmp_path / f"{link}.csv"
        argv = ["run", scenario, "--vehicle", vehicle, "--controller", link, *faults]
        assert main([*argv, "--record", str(csv)]) == 0
        assert "verdict: PASS" in capsys.readouterr().out
        runs[link] = read_recording(csv).columns
    assert np.any(runs["sil"]["fault"] != 0)  # the faults reached the ECU
    for name, values in runs["sil"].items():
        if name not in WALL_CLOCK_CHANNELS:
            np.testing.assert_array_equal(values, runs["virtual-ecu"][name], err_msg=name)


def test_without_a_compiler_the_build_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, no gcc
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(build, "build_dir", lambda: tmp_path / "fresh")  # nothing cached
    assert main(["firmware", "build"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler found" in err[0] and "build-essential" in err[0]


def test_two_processes_building_at_once_both_load(tmp_path: Path) -> None:
    """A cold cache with two test workers: each builds in a folder of its own and renames
    its library into place whole (they shared one work folder: 'file too short')."""
    import os
    import sys

    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    code = "from hstv_hil.firmware import build; assert build.load().lib.hstv_task_rx"
    procs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    errors = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errors
    assert not list(tmp_path.glob("hstv-hil/firmware-*/work-*"))  # cleaned up
