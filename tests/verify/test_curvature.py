"""`hstv-hil verify curvature`: one steering angle, one curvature, whatever the gear."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest

from hstv_hil.cli import main

GEOMETRY = {"hstv-18t": (3.80, 2.70, 4), "hstv-32t": (4.60, 2.875, 5)}  # L, B, forward gears


@pytest.fixture(scope="module", params=sorted(GEOMETRY))
def report(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """18 t with its shipped calibration (slip map in); 32 t with one written by `hstv-hil
    calibrate` just now, without a map (what a user of a new vehicle does first)."""
    tmp = tmp_path_factory.mktemp(f"curvature-{request.param}")
    png = tmp / "curvature.png"
    argv = ["verify", "curvature", "--vehicle", request.param, "--json", "--plot", str(png)]
    argv += ["--workers", "2"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        if request.param == "hstv-32t":
            cal = tmp / "c.toml"
            assert main(["calibrate", "--vehicle", request.param, "--out", str(cal)]) == 0
            argv += ["--calibration", str(cal)]
            buf.truncate(0)
            buf.seek(0)
        assert main(argv) == 0
    out: dict[str, Any] = json.loads(buf.getvalue())
    out["_png"] = png
    out["_vehicle"] = request.param
    return out


def test_rows_cover_every_gear_angle_and_law(report: dict[str, Any]) -> None:
    rows = report["rows"]
    n_gears = GEOMETRY[report["_vehicle"]][2]
    keys = {"gear", "alpha_deg", "law", "speed_mps", "k_req", "k_cmd", "k_theoretical", "k_actual"}
    assert all(keys <= set(r) for r in rows)
    assert {r["gear"] for r in rows} == {str(g + 1) for g in range(n_gears)}
    assert {r["law"] for r in rows} == {"hard-link", "paper", "paper+feedback", "paper+no-gyro"}
    assert len({r["alpha_deg"] for r in rows}) >= 3
    assert len(rows) == n_gears * 3 * 4
    assert report["all_steady"]
    assert Path(report["_png"]).stat().st_size > 10_000


def test_chosen_turns_are_within_0_3_g(report: dict[str, Any]) -> None:
    for r in report["rows"]:
        if r["law"] != "hard-link":
            assert r["speed_mps"] ** 2 * r["k_req"] <= 0.3 * 9.81


def test_the_controller_makes_the_curvature_independent_of_the_gear(
    report: dict[str, Any],
) -> None:
    assert report["cs_max_rel_dev_theoretical"] <= 0.02  # Eq. 13: k_t = (L/B) k_cmd
    assert report["fb_max_rel_dev"] <= 0.02  # with the gyro loop: k_actual = k_req
    assert report["hard_link_spread"] >= 2.0  # the baseline: radius changes with the gear
    if report["_vehicle"] == "hstv-18t":  # the shipped slip map: k_actual = k_req
        assert report["cs_max_rel_dev"] <= 0.03
    else:  # Eq. 13 alone misjudges the slip; the constant correction halves the error
        assert report["cs_max_rel_dev"] > 0.15
        assert report["no_gyro_max_rel_dev"] < 0.5 * report["cs_max_rel_dev"]


def test_summary_keys_follow_from_the_rows(report: dict[str, Any]) -> None:
    """The summary is recomputed from the rows here, independently of verify/curvature.py."""
    rows = report["rows"]
    paper = [r for r in rows if r["law"] == "paper"]
    fb = [r for r in rows if r["law"] == "paper+feedback"]
    length, gauge, _ = GEOMETRY[report["_vehicle"]]
    lb = length / gauge
    dev_t = max(abs(r["k_theoretical"] - lb * r["k_cmd"]) / (lb * r["k_cmd"]) for r in paper)
    dev_fb = max(abs(r["k_actual"] - r["k_req"]) / r["k_req"] for r in fb)
    assert report["cs_max_rel_dev_theoretical"] == pytest.approx(dev_t, abs=1e-5)
    assert report["fb_max_rel_dev"] == pytest.approx(dev_fb, abs=1e-5)
    spreads = []
    for a in {r["alpha_deg"] for r in rows}:
        ks = [r["k_actual"] for r in rows if r["law"] == "hard-link" and r["alpha_deg"] == a]
        spreads.append(max(ks) / min(ks))
    assert report["hard_link_spread"] == pytest.approx(min(spreads), rel=1e-3)


def _json(argv: list[str]) -> dict[str, Any]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        assert main(argv) == 0
    out: dict[str, Any] = json.loads(buf.getvalue())
    return out


@pytest.mark.parametrize("vehicle", sorted(GEOMETRY))
def test_without_a_gyro_the_slip_map_drives_the_required_curvature(
    vehicle: str, tmp_path: Path
) -> None:
    """The issue's target on both shipped vehicles (their calibrations carry the fitted map),
    through the executor with two workers: k_actual = k_req within 3 %, the gyro laws out."""
    png = tmp_path / "c.png"
    out = _json(
        [
            "verify",
            "curvature",
            "--vehicle",
            vehicle,
            "--no-gyro",
            "--workers",
            "2",
            "--json",
            "--plot",
            str(png),
        ]
    )
    assert {r["law"] for r in out["rows"]} == {"hard-link", "paper", "paper+no-gyro"}
    assert "fb_max_rel_dev" not in out
    assert out["cs_max_rel_dev"] <= 0.03 and out["all_steady"]
    recomputed = max(
        abs(r["k_actual"] / r["k_req"] - 1) for r in out["rows"] if r["law"] == "paper"
    )
    assert out["cs_max_rel_dev"] == pytest.approx(recomputed, abs=1e-6)
    # the map departs from Eq. 13 on purpose: k_cmd / k_req is the correction it looked up
    assert all(1.05 < r["k_cmd"] / r["k_req"] < 1.45 for r in out["rows"] if r["law"] == "paper")


def test_serial_and_two_workers_give_identical_turns() -> None:
    from hstv_hil.closedloop import controller_on
    from hstv_hil.model.params import load_vehicle
    from hstv_hil.verify.curvature import run_curvature

    vehicle = load_vehicle("hstv-32t")
    config, cal = controller_on(vehicle, "paper")
    serial = run_curvature(vehicle, config, cal, laws=("paper",), gyro=False)
    two = run_curvature(vehicle, config, cal, laws=("paper",), gyro=False, workers=2)
    assert serial.to_json() == two.to_json()
