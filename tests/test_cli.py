from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main


def test_simulate_writes_csv_and_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.csv"
    assert main(["simulate", "s-manoeuvre", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "s-manoeuvre on hstv-18t" in text and "line pressure" in text
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data.shape[0] == 1601
    assert data["t_s"][-1] == pytest.approx(16.0)
    assert abs(data["vx_m_s"][0] * 3.6 - 30.0) < 0.01


def test_verify_stage1_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "s1.png"
    assert main(["verify", "stage1", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "vx_rel_err",
        "vy_rel_err",
        "wz_rel_err",
        "vx_rel_err_vs_half_step",
        "vy_rel_err_vs_half_step",
    ):
        assert 0.0 <= out[key] <= 0.02
    assert png.exists()


def test_bench_json_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--json", "--steps", "500"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("plant_step_us_median", "plant_step_us_p99", "realtime_factor"):
        assert out[key] > 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "no-such-scenario"], "scenarios 'no-such-scenario': no such file"),
        (["simulate", "s-manoeuvre", "--dt", "0.003"], "must divide"),
        (["simulate", "s-manoeuvre", "--dt", "0.5"], "dt = 0.5: must be > 0 and <= 0.05 s"),
        (["bench", "--steps", "3"], "--steps 3"),
    ],
)
def test_cli_user_errors(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
