"""`hstv-hil verify curvature`: one steering angle, one curvature, whatever the gear."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest

from hstv_hil.cli import main
from hstv_hil.model.params import load_vehicle

GEOMETRY = {"hstv-18t": (3.80, 2.70, 4), "hstv-32t": (4.60, 2.875, 5)}  # L, B, forward gears


REGIONS = ("grid", "between", "beyond_speed", "reverse")


@pytest.fixture(scope="module", params=sorted(GEOMETRY))
def report(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """18 t with its shipped calibration (slip map in); 32 t with one written by `hstv-hil
    calibrate` just now, without a map (what a user of a new vehicle does first). The
    envelope in 2nd and R (the suite's share of it; the whole in the no-gyro test below)."""
    tmp = tmp_path_factory.mktemp(f"curvature-{request.param}")
    png = tmp / "curvature.png"
    argv = ["verify", "curvature", "--vehicle", request.param, "--json", "--plot", str(png)]
    argv += ["--workers", "2", "--gears", "2,R"]
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        if request.param == "hstv-32t":
            cal = tmp / "c.toml"
            assert main(["calibrate", "--vehicle", request.param, "--out", str(cal)]) == 0
            argv += ["--calibration", str(cal)]
            buf.truncate(0)
            buf.seek(0)
        code = main(argv)
    out: dict[str, Any] = json.loads(buf.getvalue())
    out["_png"] = png
    out["_vehicle"] = request.param
    out["_code"] = code
    out["_stderr"] = err.getvalue()
    return out


def _gears(report: dict[str, Any]) -> list[dict[str, Any]]:
    return [r for r in report["rows"] if r["region"] == "gears"]


def test_rows_cover_every_gear_angle_and_law(report: dict[str, Any]) -> None:
    rows = _gears(report)
    n_gears = GEOMETRY[report["_vehicle"]][2]
    keys = {"gear", "alpha_deg", "law", "speed_mps", "k_req", "k_cmd", "k_theoretical", "k_actual"}
    assert all(keys <= set(r) for r in rows)
    assert {r["gear"] for r in rows} == {str(g + 1) for g in range(n_gears)}
    assert {r["law"] for r in rows} == {"hard-link", "paper", "paper+feedback", "paper+no-gyro"}
    assert len({r["alpha_deg"] for r in rows}) >= 3
    assert len(rows) == n_gears * 3 * 4
    envelope = [r for r in report["rows"] if r["region"] != "gears"]
    assert {r["region"] for r in envelope} == set(REGIONS)
    assert {r["law"] for r in envelope} == {"paper", "paper+feedback"}
    assert {r["gear"] for r in envelope} == {"2", "R"}
    assert all((r["gear"] == "R") == (r["region"] == "reverse") for r in envelope)
    assert report["all_steady"]
    assert Path(report["_png"]).stat().st_size > 10_000


def test_the_envelope_stays_within_the_side_friction_it_was_fitted_for(
    report: dict[str, Any],
) -> None:
    """0.6 mu_y g at the speed keeper's speed (v_x); the row's speed is |v|, which the
    sideslip (up to ~10 deg at the envelope's edge) puts a few per cent higher."""
    mu_y = load_vehicle(report["_vehicle"]).soil.mu_y_max
    for r in report["rows"]:
        if r["region"] != "gears":
            assert r["speed_mps"] ** 2 * r["k_req"] <= 0.6 * mu_y * 9.81 * 1.04


def test_chosen_turns_are_within_0_3_g(report: dict[str, Any]) -> None:
    for r in _gears(report):
        if r["law"] != "hard-link":
            assert r["speed_mps"] ** 2 * r["k_req"] <= 0.3 * 9.81


def test_the_controller_makes_the_curvature_independent_of_the_gear(
    report: dict[str, Any],
) -> None:
    assert report["cs_max_rel_dev_theoretical"] <= 0.02  # Eq. 13: k_t = (L/B) k_cmd
    # with the gyro loop: k_actual = k_req, over the envelope too (32 t: learning from the
    # constant correction, 2.3 % at its edge)
    assert report["fb_max_rel_dev"] <= 0.03
    assert report["hard_link_spread"] >= 2.0  # the baseline: radius changes with the gear
    if report["_vehicle"] == "hstv-18t":  # the shipped slip map: k_actual = k_req
        assert report["cs_max_rel_dev"] <= 0.03
        assert report["_code"] == 0 and report["failures"] == []
    else:  # Eq. 13 alone misjudges the slip; the constant correction halves the error
        assert report["cs_max_rel_dev"] > 0.15
        assert report["no_gyro_max_rel_dev"] < 0.5 * report["cs_max_rel_dev"]
        # a verdict: exit 1, the failing law and its worst turn named
        assert report["_code"] == 1 and report["failures"][0].startswith("paper: ")
        assert "FAIL paper: " in report["_stderr"] and "worst " in report["failures"][0]


def test_summary_keys_follow_from_the_rows(report: dict[str, Any]) -> None:
    """The summary is recomputed from the rows here, independently of verify/curvature.py."""
    rows = report["rows"]
    paper = [r for r in _gears(report) if r["law"] == "paper"]
    fb = [r for r in rows if r["law"] == "paper+feedback"]
    for key, law in (("cs_max_rel_dev", "paper"), ("fb_max_rel_dev", "paper+feedback")):
        for region in REGIONS:
            mine = [r for r in rows if r["law"] == law and r["region"] == region]
            worst = max(abs(r["k_actual"] - r["k_req"]) / r["k_req"] for r in mine)
            assert report[f"{key}_{region}"] == pytest.approx(worst, abs=1e-5)
    length, gauge, _ = GEOMETRY[report["_vehicle"]]
    lb = length / gauge
    dev_t = max(abs(r["k_theoretical"] - lb * r["k_cmd"]) / (lb * r["k_cmd"]) for r in paper)
    dev_fb = max(abs(r["k_actual"] - r["k_req"]) / r["k_req"] for r in fb)
    assert report["cs_max_rel_dev_theoretical"] == pytest.approx(dev_t, abs=1e-5)
    assert report["fb_max_rel_dev"] == pytest.approx(dev_fb, abs=1e-5)
    spreads = []
    hard = [r for r in rows if r["law"] == "hard-link"]
    for a in {r["alpha_deg"] for r in hard}:
        ks = [r["k_actual"] for r in hard if r["alpha_deg"] == a]
        spreads.append(max(ks) / min(ks))
    assert report["hard_link_spread"] == pytest.approx(min(spreads), rel=1e-3)


def _json(argv: list[str]) -> dict[str, Any]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        assert main(argv) == 0
    out: dict[str, Any] = json.loads(buf.getvalue())
    return out


@pytest.mark.parametrize(("vehicle", "gears"), [("hstv-18t", None), ("hstv-32t", "1,5,R")])
def test_without_a_gyro_the_slip_map_drives_the_required_curvature(
    vehicle: str, gears: str | None, tmp_path: Path
) -> None:
    """The issue's target on both shipped vehicles (their calibrations carry the fitted map):
    the gear comparison and the envelope (18 t whole; 32 t its lowest and highest gear and R:
    the whole is in docs/control.md), through the executor with two workers: k_actual =
    k_req within 3 % in every region, the gyro laws out."""
    png = tmp_path / "c.png"
    argv = ["verify", "curvature", "--vehicle", vehicle, "--no-gyro", "--workers", "2"]
    argv += ["--json", "--plot", str(png)] + (["--gears", gears] if gears else [])
    out = _json(argv)
    assert {r["law"] for r in out["rows"]} == {"hard-link", "paper", "paper+no-gyro"}
    assert "fb_max_rel_dev" not in out
    assert out["cs_max_rel_dev"] <= 0.03 and out["all_steady"] and out["failures"] == []
    assert all(out[f"cs_max_rel_dev_{region}"] <= 0.03 for region in REGIONS)
    paper = [r for r in out["rows"] if r["law"] == "paper"]
    recomputed = max(abs(r["k_actual"] / r["k_req"] - 1) for r in paper)
    assert out["cs_max_rel_dev"] == pytest.approx(recomputed, abs=1e-6)
    if gears is None:  # every gear and R
        assert {r["gear"] for r in paper} == {"1", "2", "3", "4", "R"}
    # the map departs from Eq. 13 on purpose: k_cmd / k_req is the correction it looked up
    assert all(1.0 < r["k_cmd"] / r["k_req"] < 1.45 for r in paper)


def test_serial_and_two_workers_give_identical_turns() -> None:
    from hstv_hil.closedloop import controller_on
    from hstv_hil.model.params import load_vehicle
    from hstv_hil.verify.curvature import run_curvature

    vehicle = load_vehicle("hstv-32t")
    config, cal = controller_on(vehicle, "paper")
    serial = run_curvature(vehicle, config, cal, laws=("paper",), gyro=False)
    two = run_curvature(vehicle, config, cal, laws=("paper",), gyro=False, workers=2)
    assert serial.to_json() == two.to_json()
