"""`hstv-hil calibrate --fit-slip`: the slip map's fit converges over its envelope, holds
between its points, says when it does not, and survives the calibration file."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from hstv_hil.closedloop import calibration_from_vehicle, controller_on
from hstv_hil.control.calibration import load_calibration
from hstv_hil.model.params import load_vehicle
from hstv_hil.verify.calibrate import FIT_PASSES, FIT_TOLERANCE, SlipFit, fit_slip_map
from hstv_hil.verify.curvature import TurnCase, law_configs, steady_turn
from hstv_hil.verify.envelope import gear_envelope, gear_speed

LIGHT = Path(__file__).parents[1] / "data" / "light-soft-12t.toml"


@pytest.fixture(scope="module")
def fit(tmp_path_factory: pytest.TempPathFactory) -> tuple[SlipFit, Path]:
    """The 32 t vehicle's 2nd gear and R over their whole envelopes."""
    from hstv_hil.verify.calibrate import write_calibration

    vehicle = load_vehicle("hstv-32t")
    config, _ = controller_on(vehicle, "paper")
    result = fit_slip_map(vehicle, config, gears=("2", "R"))
    path = tmp_path_factory.mktemp("cal") / "c.toml"
    write_calibration(result, path)
    return result, path


def test_the_fit_converges_over_its_envelope_and_holds_between(fit: tuple[SlipFit, Path]) -> None:
    result, _ = fit
    assert result.passes[0] > 0.2  # Eq. 13 alone: the slip it leaves
    assert result.passes[-1] <= FIT_TOLERANCE and len(result.passes) <= FIT_PASSES
    assert result.between_max_rel_dev is not None and result.between_max_rel_dev <= 0.015
    assert result.failures() == [] and result.steady_fraction == 1.0
    assert {m.gear for m in result.calibration.slip_map} == {"2", "R"}


def test_the_fit_drives_only_turns_the_vehicle_can_make(fit: tuple[SlipFit, Path]) -> None:
    """Every turn of the fit within 0.6 mu_y g and the HSSM's reach with its reserve, the
    speeds from the launch clutch half engaged to rated engine speed (verify/envelope.py)."""
    result, _ = fit
    vehicle = load_vehicle("hstv-32t")
    assert result.grid is not None and result.between is not None
    cal = calibration_from_vehicle(vehicle)
    lo = gear_speed(cal, "2", 0.5 * (850.0 + 1250.0))  # the 32 t vehicle's clutch band
    hi = gear_speed(cal, "2", vehicle.engine.rated_rpm)
    for p in result.grid.points + result.between.points:
        assert p.k_req * p.speed_m_s**2 <= 0.6 * vehicle.soil.mu_y_max * 9.81 * (1 + 1e-9)
        assert p.k_req <= 0.6 * cal.max_curvature_theoretical(p.gear) / cal.slip_ratio + 1e-12
        if p.gear == "2":
            assert lo * (1 - 1e-9) <= p.speed_m_s <= hi * (1 + 1e-9)
        else:
            assert p.speed_m_s < 0.0  # R: backwards


def test_the_written_map_drives_the_required_curvature_off_its_points(
    fit: tuple[SlipFit, Path],
) -> None:
    """Read back from the file (6 digits), on the controller, at a speed and curvature of
    no grid point, forwards in 2nd and backwards in R: an independent run, measured from the
    plant's yaw rate and speed."""
    result, path = fit
    cal = load_calibration(str(path))
    assert {m.gear for m in cal.slip_map} == {"2", "R"}
    fitted = {m.gear: m.correction for m in result.calibration.slip_map}
    for m in cal.slip_map:
        assert m.correction == pytest.approx(fitted[m.gear], rel=1e-5)
    vehicle = load_vehicle("hstv-32t")
    config, _ = controller_on(vehicle, "paper")
    paper = law_configs(config)["paper"]
    for gear in ("2", "R"):
        env = gear_envelope(vehicle, cal, gear, paper.law.k_max_1_m)
        speed = gear_speed(cal, gear, 1650.0)
        k_req = 0.55 * env.k_limit(speed)
        alpha = paper.law.inverse(k_req, 0.0)
        r = steady_turn(TurnCase(vehicle, paper, cal, gear, alpha, speed, gyro=False))
        assert r.steady and abs(r.k_actual / k_req - 1) <= 0.015, gear
        assert 1.05 < r.correction < 1.5


def test_the_fit_stores_its_quality_and_reads_it_back(fit: tuple[SlipFit, Path]) -> None:
    result, path = fit
    quality = load_calibration(str(path)).fit
    assert quality is not None and not quality.forced
    assert quality.grid_max_rel_dev == pytest.approx(result.passes[-1], rel=1e-5)
    assert quality.grid_tolerance == FIT_TOLERANCE and quality.steady_fraction == 1.0
    assert quality.lateral_fraction == 0.6


def _calibrate(argv: list[str]) -> tuple[int, dict[str, object], str]:
    from hstv_hil.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["calibrate", "--fit-slip", "--json", *argv])
    return code, json.loads(out.getvalue()), err.getvalue()


def test_a_fit_past_its_tolerance_is_refused_and_marked_when_forced(tmp_path: Path) -> None:
    """The light vehicle on soft soil (tests/data) in 6th up to 0.8 mu_y g: near spinning out
    the curvature answers the correction 2-4 times over and no map holds 0.5 %. Without
    --force: exit 1, nothing written, where it failed said; with it: written and marked."""
    out = tmp_path / "light.toml"
    argv = ["--vehicle", str(LIGHT), "--gears", "6", "--lateral-fraction", "0.8"]
    code, info, err = _calibrate([*argv, "--out", str(out)])
    assert code == 1 and not out.exists() and info["written"] is False
    assert "not written (--force writes it)" in err and "the slip map misses its target" in err
    failures = info["slip_map"]["failures"]  # type: ignore[index]
    assert failures and "gear 6" in failures[0] and "off by more than" in failures[0]
    code, info, _ = _calibrate([*argv, "--out", str(out), "--force"])
    assert code == 1 and info["written"] is True
    text = out.read_text()
    assert text.startswith("# FORCED: written with --force")
    quality = load_calibration(str(out)).fit
    assert quality is not None and quality.forced and quality.lateral_fraction == 0.8
    assert max(quality.grid_max_rel_dev, quality.between_max_rel_dev) > 0.005


def test_calibrate_refuses_a_gear_the_vehicle_has_not(tmp_path: Path) -> None:
    from hstv_hil.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["calibrate", "--fit-slip", "--gears", "7", "--out", str(tmp_path / "x")])
    assert code == 2 and "'7' is not a gear that drives (1, 2, 3, 4, R)" in err.getvalue()
    with contextlib.redirect_stderr(err):
        code = main(["calibrate", "--gears", "2", "--out", str(tmp_path / "x")])
    assert code == 2 and "shape the slip map: add --fit-slip" in err.getvalue()
    assert not (tmp_path / "x").exists()
