from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from hstv_hil.cli import main
from hstv_hil.config import CONFIG_ROOTS, ConfigError, resolve
from hstv_hil.control.controller import load_controller
from hstv_hil.model.params import load_vehicle

SHIPPED = resolve("vehicle", "hstv-18t")


def write_variant(tmp_path: Path, edit: str, find: str | None = None) -> Path:
    text = SHIPPED.read_text()
    if find is not None:
        assert find in text
        text = text.replace(find, edit)
    else:
        text += edit
    path = tmp_path / "variant.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("find", "replace", "message"),
    [
        ("mass_kg = 18700.0\n", "", "body.mass_kg: missing (expected a number in kg)"),
        ("mass_kg = 18700.0", 'mass_kg = "heavy"', "body.mass_kg = 'heavy': must be a number"),
        ("mass_kg = 18700.0", "mass_kg = -5.0", "body.mass_kg = -5.0: must be > 0 kg"),
        (
            "forward_ratios = [4.8, 2.9, 1.85, 1.18]",
            "forward_ratios = [4.8, 1.85, 2.9, 1.18]",
            "transmission.forward_ratios = [4.8, 1.85, 2.9, 1.18]: must be strictly decreasing",
        ),
        (
            "cg_height_m = 1.0",
            "cg_height_m = 1.0\nwheelbase_m = 3.0",
            "body.wheelbase_m: unknown key",
        ),
        (
            "road_wheels_per_side = 6",
            "road_wheels_per_side = 6.5",
            "body.road_wheels_per_side = 6.5: must be a whole number",
        ),
        ("reverse_ratio = -4.8", "reverse_ratio = 4.8", "transmission.reverse_ratio = 4.8"),
    ],
)
def test_bad_vehicle_config_gives_one_clear_error(
    tmp_path: Path, find: str, replace: str, message: str
) -> None:
    path = write_variant(tmp_path, replace, find)
    with pytest.raises(ConfigError) as exc:
        load_vehicle(str(path))
    assert str(exc.value).startswith(str(path))
    assert message in str(exc.value)


def test_cli_reports_config_error_without_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_variant(tmp_path, "mass_kg = -1.0", "mass_kg = 18700.0")
    assert main(["simulate", "s-manoeuvre", "--vehicle", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "body.mass_kg = -1.0: must be > 0 kg" in err
    assert "Traceback" not in err


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[body\nmass_kg = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_vehicle(str(bad))
    with pytest.raises(ConfigError, match="file not found"):
        load_vehicle(str(tmp_path / "nope.toml"))
    with pytest.raises(ConfigError, match="known: hstv-18t"):
        load_vehicle("no-such-vehicle")


def test_shipped_vehicle_matches_design_parameter_set() -> None:
    v = load_vehicle()
    raw = tomllib.loads(SHIPPED.read_text())
    assert raw["body"]["mass_kg"] == v.body.mass_kg == 18700.0
    assert v.transmission.forward_ratios == (4.8, 2.9, 1.85, 1.18)
    assert v.gear_names() == ("R", "N", "1", "2", "3", "4")
    # 368 kW at rated speed
    rated_torque = dict(zip(v.engine.torque_curve_rpm, v.engine.torque_curve_nm, strict=True))
    power_kw = rated_torque[2600.0] * 2600 * 2 * 3.141592653589793 / 60 / 1000
    assert power_kw == pytest.approx(368.0, rel=0.01)


SHIPPED_CONTROLLERS = sorted(
    {p.stem for r in CONFIG_ROOTS for p in (r / "controller").glob("*.toml")}
)


@pytest.mark.parametrize("name", SHIPPED_CONTROLLERS)
def test_shipped_controller_configs_load(name: str) -> None:
    config, cal = load_controller(name)
    assert config.name == name
    assert cal.gear_ratios["N"] == 0.0


def test_controller_config_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "c.toml"
    bad.write_text('[law]\nname = "bicycle"\n')
    with pytest.raises(ConfigError, match=r"c.toml: law.name = 'bicycle': must be one of"):
        load_controller(str(bad))
    bad.write_text('calibration = "nope"\n')
    with pytest.raises(ConfigError, match="calibration 'nope': no such file"):
        load_controller(str(bad))
    bad.write_text("[feedback]\ncorrection_min = 3.0\n")
    with pytest.raises(ConfigError, match=r"feedback\.correction_min = 3\.0: must be > 0 and <= 1"):
        load_controller(str(bad))
