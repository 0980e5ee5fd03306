"""The README's quick starts, run as a new user would paste them, in a folder of their own.
Where a line needs what this machine has not, it is changed as little as it takes and the
change is said here: the window's line runs up to where it needs a screen (and must say so);
the bench's adapter (`--bus-config pcan-usb`) becomes a `bus serve` bus with the C ECU on
it; the acceptance suite runs one case (the whole suite is paced on the wall clock, 200 s).
Verdicts that time an ECU on the wall clock are checked to agree with their exit code, not
to pass: a loaded machine may make an answer late, and then FAIL / exit 1 is the right
outcome."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ONE_CASE = ["--case", "law-curvature-request"]


def quick_start(title: str) -> list[str]:
    """The lines of the sh block under the README heading ``### title``."""
    text = (ROOT / "README.md").read_text()
    section = text.split(f"### {title}\n", 1)[1]
    block = re.search(r"```sh\n(.*?)```", section, flags=re.S)
    assert block is not None, title
    lines = [line for line in block.group(1).splitlines() if line.strip()]
    assert len(lines) <= 10, f"{title}: a quick start is at most 10 lines"
    return lines


def env() -> dict[str, str]:
    out = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out.pop("QT_QPA_PLATFORM", None)
    out["PATH"] = f"{BIN}{os.pathsep}{out.get('PATH', '')}"
    return out


def sh(line: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", "-c", line], cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout
    )


def test_the_test_drivers_quick_start(tmp_path: Path) -> None:
    lines = quick_start("A test driver")
    for line in lines:
        done = sh(line, tmp_path)
        if line.startswith("hstv-hil gui"):  # no screen here: says so, names the headless way
            assert done.returncode == 2 and "no window can open here" in done.stderr, line
            assert "hstv-hil race run --campaign week.sqlite" in done.stderr
        else:
            assert done.returncode == 0, (line, done.stderr)
    assert (tmp_path / "slalom.png").stat().st_size > 10_000
    assert "<html" in (tmp_path / "week.html").read_text()[:500].lower()


@pytest.fixture
def bus_with_the_c_ecu(tmp_path: Path) -> Iterator[str]:
    server = subprocess.Popen(
        [BIN / "hstv-hil", "bus", "serve", "--port", "0"], stderr=subprocess.PIPE, text=True
    )
    assert server.stderr is not None
    match = re.search(r" at (ws://\S+/): join", server.stderr.readline())
    assert match
    url = match.group(1)
    ecu = subprocess.Popen(
        [BIN / "hstv-hil", "ecu", "--sil", "--interface", "remote", "--channel", url],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert ecu.stderr is not None and ecu.stderr.readline().startswith("software ECU")
    try:
        yield url
    finally:
        for proc in (ecu, server):
            proc.terminate()
            proc.wait(20)


def test_the_bench_engineers_quick_start(tmp_path: Path, bus_with_the_c_ecu: str) -> None:
    bus = f"--interface remote --channel {bus_with_the_c_ecu}"
    outcomes = {}
    for line in quick_start("A bench engineer"):
        run = line.replace("--bus-config pcan-usb", bus)
        if "test ecu-acceptance" in run:
            run += " " + shlex.join(ONE_CASE)
        done = sh(run, tmp_path)
        outcomes[line.split()[1] + (" --probe" if "--probe" in line else "")] = done
        if line.startswith(("hstv-hil doctor", "hstv-hil firmware")):
            assert done.returncode == 0, (line, done.stdout, done.stderr)
    probe = outcomes["hil --probe"].stdout.splitlines()
    assert probe[0].startswith("ECU answered after")
    assert outcomes["hil --probe"].returncode == (0 if probe[-1].startswith("PASS") else 1)
    hil = json.loads(outcomes["hil"].stdout)
    assert hil["ecu_commands"] > 0 and outcomes["hil"].returncode == (hil["verdict"] != "PASS")
    suite = (tmp_path / "bench.xml").read_text()
    failed = 'failures="1"' in suite or 'errors="1"' in suite
    assert 'tests="1"' in suite and outcomes["test"].returncode == int(failed)
    assert (tmp_path / "ttc580" / "hstv_task.c").exists()


def test_the_ci_maintainers_quick_start(tmp_path: Path) -> None:
    lines = quick_start("A CI maintainer")
    script = "\n".join(
        line + (" " + shlex.join(ONE_CASE) if "test ecu-acceptance" in line else "")
        for line in lines
    )
    done = sh(script, tmp_path)
    suite = (tmp_path / "acceptance.xml").read_text()
    assert 'tests="1"' in suite, (done.stdout, done.stderr)
    assert "ECU answered after" in done.stdout
    failed = 'failures="1"' in suite or 'errors="1"' in suite
    assert done.returncode == int(failed), (done.stdout, done.stderr)
