"""docs/ecu.md's footprint table is what the build measures (firmware/footprint.py), so the
numbers an ECU integrator plans with cannot go stale again (issue 26: 1 096 B documented,
10 168 B measured)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hstv_hil.firmware import footprint

DOCS = Path(__file__).resolve().parents[2] / "docs" / "ecu.md"


@pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler"
)
def test_the_docs_hold_the_measured_footprint() -> None:
    fp = footprint.measure()
    section = footprint.docs_section(DOCS)
    if section.splitlines()[0] != footprint.host_line(fp):
        pytest.skip(f"the docs were measured on another host: {section.splitlines()[0]}")
    assert section == footprint.markdown(fp), "run: hstv-hil firmware footprint --docs docs/ecu.md"
    assert fp.sizes["hstv_task_t"] < fp.sizes["hstv_controller_t"] + 200  # one calibration copy
    for fn in ("hstv_task_rx", "hstv_task_10ms", "hstv_controller_step"):
        assert 0 < fp.frames[fn][0] < 1024 and fp.frames[fn][1] == "static", (fn, fp.frames[fn])
