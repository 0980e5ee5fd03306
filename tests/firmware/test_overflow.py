"""The C task's counters at the end of their range, under UBSan: a fault pending and a
silence lasting 2^31 ticks (248 days at 10 ms) must neither overflow (undefined behaviour in
C) nor wrap back to "no fault" / "answering" (issue 26). The counters are set next to
INT_MAX and stepped past it, rather than counted up for 248 days of calls."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hstv_hil.cli import main

DRIVER = r"""
#include <limits.h>
#include <stdio.h>
#include "hstv_calibration.h"
#include "hstv_task.h"

int main(void)
{
    static hstv_task_t t;
    hstv_frame_t out;
    int i, sent = 0;
    hstv_task_init(&t, &HSTV_CALIBRATION, &HSTV_CONFIG);
    t.cycles_silent = INT_MAX - 5;           /* silent for ~2^31 periods */
    for (i = 0; i < 10; i++) sent += hstv_task_10ms(&t, &out);
    t.controller.pending_fault = 1;          /* a fault pending for ~2^31 ticks */
    t.controller.pending_ticks = INT_MAX - 5;
    t.controller.ticks = 4294967295ULL;      /* 2^32 - 1: a 32-bit count would wrap next */
    for (i = 0; i < 10; i++) {
        hstv_measurements_t m = t.m;
        (void)hstv_controller_step(&t.controller, &m);
    }
    printf("%d %d %d %llu\n", sent, t.safe_mode, t.cycles_silent, t.controller.ticks);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc with UBSan")
def test_counters_saturate_under_ubsan(tmp_path: Path) -> None:
    assert main(["firmware", "export", str(tmp_path)]) == 0
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    sources = [str(tmp_path / n) for n in ("driver.c", "hstv_task.c", "hstv_controller.c")]
    sources.append(str(tmp_path / "hstv_can.c"))
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-g"]
    flags += ["-fsanitize=undefined", "-fno-sanitize-recover=all", "-ftrapv"]
    subprocess.run(
        ["gcc", *flags, "-I", str(tmp_path), *sources, "-o", str(exe), "-lm"], check=True
    )
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr  # UBSan aborts (non-zero) on a signed overflow
    assert "runtime error" not in run.stderr
    sent, safe_mode, silent, ticks = run.stdout.split()
    assert int(sent) == 10 and int(safe_mode) == 1  # still timed out: safe commands every period
    assert int(silent) == 2**31 - 1 - 5  # past the timeout it counts no further (no wrap)
    assert int(ticks) == 4294967295 + 10  # past 2^32: 64 bits
