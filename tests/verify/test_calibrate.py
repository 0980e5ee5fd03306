"""`hstv-hil calibrate --fit-slip`: the slip map's fit converges on its grid, holds between
its points, and survives the calibration file."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from hstv_hil.closedloop import controller_on
from hstv_hil.control.calibration import load_calibration
from hstv_hil.model.params import load_vehicle
from hstv_hil.verify.calibrate import (
    FIT_TOLERANCE,
    FitGrid,
    fit_slip_map,
    forced,
    gear_envelope,
    write_calibration,
)
from hstv_hil.verify.curvature import TurnCase, gear_speed, law_configs, steady_turn

# one gear, 2 x 2 points, checked at the middle of the cell: the fit, made small
GRID = FitGrid(
    rpm=(1500.0, 2100.0),
    fractions=(0.2, 1.0),
    between_rpm=(1800.0,),
    between_fractions=(0.6,),
    gears=("2",),
)


@pytest.fixture(scope="module")
def fit(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, Path]:
    vehicle = load_vehicle("hstv-32t")
    config, _ = controller_on(vehicle, "paper")
    result = fit_slip_map(vehicle, config, grid=GRID)
    path = tmp_path_factory.mktemp("cal") / "c.toml"
    write_calibration(result, path)
    return result, path


def test_the_fit_converges_on_its_grid_and_holds_between(fit: tuple[object, Path]) -> None:
    result, _ = fit
    passes = result.passes  # type: ignore[attr-defined]
    assert passes[0] > 0.2  # Eq. 13 alone: the slip it leaves
    assert passes[-1] <= FIT_TOLERANCE and len(passes) <= 4
    assert all(b < a for a, b in itertools.pairwise(passes))
    assert result.between_max_rel_dev <= 0.03  # type: ignore[attr-defined]


def test_the_written_map_drives_the_required_curvature_between_its_points(
    fit: tuple[object, Path],
) -> None:
    """Read back from the file (6 digits), on the controller, at a point of no grid: an
    independent run, measured from the plant's yaw rate and speed."""
    result, path = fit
    cal = load_calibration(str(path))
    (gear_map,) = cal.slip_map
    assert gear_map.gear == "2" and len(gear_map.correction) == 4
    fitted = result.calibration.slip_map[0]  # type: ignore[attr-defined]
    assert gear_map.correction == pytest.approx(fitted.correction, rel=1e-5)
    vehicle = load_vehicle("hstv-32t")
    config, _ = controller_on(vehicle, "paper")
    paper = law_configs(config)["paper"]
    k_req = 0.45 * gear_envelope(cal, "2", paper.law.k_max_1_m)
    turn = TurnCase(
        vehicle,
        paper,
        cal,
        "2",
        paper.law.inverse(k_req, 0.0),
        gear_speed(cal, "2", 1650.0),
        gyro=False,
    )
    r = steady_turn(turn)
    assert r.steady and abs(r.k_actual / k_req - 1) <= 0.03
    assert 1.05 < r.correction < 1.5


def test_the_fit_stores_its_quality_and_reads_it_back(fit: tuple[object, Path]) -> None:
    result, path = fit
    quality = load_calibration(str(path)).fit
    assert quality is not None and not quality.forced
    assert quality.grid_max_rel_dev == pytest.approx(result.passes[-1], rel=1e-5)  # type: ignore[attr-defined]
    assert quality.grid_tolerance == FIT_TOLERANCE and quality.steady_fraction == 1.0
    assert result.failures() == []  # type: ignore[attr-defined]


LIGHT = Path(__file__).parents[1] / "data" / "light-soft-12t.toml"


def test_a_fit_past_its_tolerance_names_where_and_is_marked_when_forced(tmp_path: Path) -> None:
    """The light vehicle on soft soil (tests/data): 6th gear at speed, on two points only."""
    vehicle = load_vehicle(str(LIGHT))
    config, _ = controller_on(vehicle, "paper")
    grid = FitGrid(rpm=(1900.0, 2200.0), fractions=(0.3, 1.0), between_rpm=(2050.0,),
                   between_fractions=(0.65,), gears=("6",))  # fmt: skip
    result = fit_slip_map(vehicle, config, grid=grid)
    failures = result.failures()
    assert failures and "gear 6" in failures[0] and "off by more than 0.5%" in failures[0]
    marked = forced(result)
    path = tmp_path / "forced.toml"
    write_calibration(marked, path)
    text = path.read_text()
    assert text.startswith("# FORCED: written with --force") and failures[0] in text
    quality = load_calibration(str(path)).fit
    assert quality is not None and quality.forced
    assert quality.grid_max_rel_dev > quality.grid_tolerance


def test_calibrate_refuses_to_write_a_fit_that_misses_its_targets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The whole envelope on the light vehicle on soft soil: exit 1, nothing written, each
    miss said with its gear, speed and curvature."""
    from hstv_hil.cli import main

    out = tmp_path / "light.toml"
    assert main(["calibrate", "--vehicle", str(LIGHT), "--fit-slip", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert not out.exists() and "not written (--force writes it)" in err
    assert "the slip map misses its target at the map's points" in err and "gear " in err
