from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hstv_hil.model.params import VehicleParams
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.verify.stage1 import plot_stage1, relative_error, run_stage1


def test_relative_error_definition() -> None:
    ref = np.array([0.0, 2.0, -4.0])
    assert relative_error(ref + np.array([0.0, 0.4, 0.0]), ref) == pytest.approx(0.1)


def test_stage1_meets_the_paper_and_issue_bounds(vehicle: VehicleParams, tmp_path: Path) -> None:
    result = run_stage1(vehicle, load_scenario("s-manoeuvre"))
    errors = result.errors()
    assert errors["vx_rel_err"] <= 0.02 and errors["vy_rel_err"] <= 0.02
    assert errors["vx_rel_err_vs_half_step"] <= 0.05
    assert errors["vy_rel_err_vs_half_step"] <= 0.05
    # the manoeuvre really turns both ways
    wz = result.reference[:, 2]
    assert wz.max() > 0.1 and wz.min() < -0.1
    png = tmp_path / "stage1.png"
    plot_stage1(result, png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
