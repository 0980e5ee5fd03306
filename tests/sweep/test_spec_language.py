"""The sweep spec's language: crossed factors (paired by design point), derived fields,
conditional factors, distributions, constraints, and what is refused, on the specs'
cases alone; and ``sweep case``, which runs one case again and draws and records it."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hstv_hil.config import ConfigError
from hstv_hil.record.reader import read_recording
from hstv_hil.sweep.spec import load_spec, parse_spec

ROOT = Path(__file__).resolve().parents[2]


def spec(**tables: Any) -> Any:
    base = {"case": {"kind": "steady-turn", "gear": "2", "speed_kmh": 15.0, "steering_deg": 20.0}}
    return parse_spec({**base, **tables}, "", "t")


def test_laws_crossed_with_an_lhs_are_paired_by_point() -> None:
    s = load_spec("laws-paired")
    cases, points = s.cases(), s.points()
    assert len(cases) == 12 * 4 and sorted(set(points)) == list(range(12))
    design = ("vehicle.body.mass_kg", "soil.mu_y_max", "scenario.initial.speed_kmh")
    for p in range(12):
        same = [c for c, q in zip(cases, points, strict=True) if q == p]
        assert sorted(c["controller"] for c in same) == sorted(
            ["paper", "progressive", "speed-limited", "hard-link"]
        )
        assert len({tuple(c[k] for k in design) for c in same}) == 1  # one point, four laws


def test_the_derived_yaw_inertia_and_the_held_speed() -> None:
    """From each case's mass and the vehicle file's own hull (read here from the TOML)."""
    body = tomllib.loads((ROOT / "configs/vehicle/hstv-18t.toml").read_text())["body"]
    width = body["track_gauge_m"] + body["track_width_m"]
    for case in load_spec("laws-paired").cases():
        m = case["vehicle.body.mass_kg"]
        assert case["vehicle.body.yaw_inertia_kg_m2"] == pytest.approx(
            m * (body["hull_length_m"] ** 2 + width**2) / 12, rel=1e-12
        )
        assert case["scenario.channels.speed_kmh.value"] == [case["scenario.initial.speed_kmh"]]


def test_a_laws_own_parameter_only_with_that_law() -> None:
    cases = load_spec("laws-paired").cases()
    ratio = "controller.law.centre_to_lock_ratio"
    assert all((ratio in c) == (c["controller"] == "progressive") for c in cases)
    cross = [{"name": "controller", "values": ["paper", "progressive"]}]
    vary = [{"name": ratio, "low": 1.5, "high": 3.0}]
    with pytest.raises(
        ConfigError, match="only the progressive law reads it, and this case's law is linear"
    ):
        spec(cross=cross, vary=vary, design={"kind": "random", "cases": 3})


def test_distributions_have_their_moments() -> None:
    s = spec(
        design={"kind": "lhs", "cases": 2000, "seed": 3},
        vary=[
            {"name": "vehicle.body.mass_kg", "dist": "normal", "mean": 18000.0, "sd": 1000.0},
            {"name": "soil.mu_y_max", "dist": "log-uniform", "low": 0.4, "high": 0.8},
            {"name": "vehicle.body.road_wheels_per_side", "dist": "integer", "low": 4, "high": 8},
            {"name": "gear", "values": ["1", "2"], "weights": [3.0, 1.0]},
        ],
    )
    cases = s.cases()
    mass = np.array([c["vehicle.body.mass_kg"] for c in cases])
    assert abs(mass.mean() - 18000) < 30 and abs(mass.std() - 1000) < 30
    mu = np.array([c["soil.mu_y_max"] for c in cases])
    assert mu.min() >= 0.4 and mu.max() <= 0.8 and abs(np.median(mu) - math.sqrt(0.32)) < 0.01
    wheels = [c["vehicle.body.road_wheels_per_side"] for c in cases]
    assert set(wheels) == {4, 5, 6, 7, 8} and all(isinstance(w, int) for w in wheels)
    share = sum(c["gear"] == "1" for c in cases) / len(cases)
    assert abs(share - 0.75) < 0.01


def test_a_constraint_drops_points_and_dropping_all_is_refused() -> None:
    vary = [{"name": "soil.mu_y_max", "low": 0.4, "high": 1.0}]  # mu_x_max is 0.8 in the file
    s = spec(vary=vary, design={"kind": "random", "cases": 200, "seed": 1},
             constraint=[{"expr": "soil.mu_y_max <= soil.mu_x_max"}])  # fmt: skip
    cases, dropped = s.layout.cases, s.layout.dropped
    assert all(c["soil.mu_y_max"] <= 0.8 for c in cases) and len(cases) + dropped == 200
    assert 50 < dropped < 85  # a third of [0.4, 1.0] lies above 0.8
    with pytest.raises(ConfigError, match="the constraints drop every one of the 200 cases"):
        spec(vary=vary, design={"kind": "random", "cases": 200},
             constraint=[{"expr": "soil.mu_y_max > 2"}])  # fmt: skip


@pytest.mark.parametrize(
    ("expr", "message"),
    [
        ("__import__('os')", "is not allowed"),
        ("vehicle.body.mass_kg.real", "has no such field"),
        ("mass +", "not an expression"),
        ("[x for x in gear]", "is not allowed"),
    ],
)
def test_what_an_expression_may_not_do(expr: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        spec(
            vary=[{"name": "engine_rpm", "low": 1300.0, "high": 1800.0, "steps": 2}],
            derive=[{"name": "vehicle.body.yaw_inertia_kg_m2", "expr": expr}],
        )


def test_a_grid_of_a_normal_is_refused() -> None:
    with pytest.raises(ConfigError, match="a normal has no grid"):
        spec(vary=[{"name": "soil.mu_y_max", "dist": "normal", "mean": 0.6, "sd": 0.05}])


def test_sweep_case_reruns_a_case_as_the_sweep_did_and_draws_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two laws crossed with two speeds, run serially; one case run again from the stored
    spec: its metrics equal the dataset's row, its run drawn and written out."""
    from hstv_hil.cli import main

    spec_file = tmp_path / "two-laws.toml"
    spec_file.write_text(
        'metrics = ["yaw_rate_max_rad_s", "path_deviation_max_m"]\n'
        '[case]\nkind = "scenario"\nscenario = "step-steer-wheel"\n'
        '[design]\nkind = "grid"\n'
        '[[cross]]\nname = "controller"\nvalues = ["paper", "progressive"]\n'
        '[[vary]]\nname = "scenario.initial.speed_kmh"\nlow = 15.0\nhigh = 20.0\nsteps = 2\n'
        '[[derive]]\nname = "scenario.channels.speed_kmh.value"\n'
        'expr = "[scenario.initial.speed_kmh]"\n'
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec_file), "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    png, mf4 = tmp_path / "case.png", tmp_path / "case.mf4"
    assert main(["sweep", "case", str(out), "3", "--plot", str(png), "--record", str(mf4)]) == 0
    text = capsys.readouterr().out
    assert "case 3 of two-laws (design point 1)" in text and "controller" in text
    assert "the same as the sweep's row" in text
    recording = read_recording(mf4)  # asammdf reads it back
    assert png.stat().st_size > 20_000 and recording.rows == 401  # 4 s, both ends
    yaw = recording.columns["yaw_rate_rad_s"]
    assert abs(yaw).max() == pytest.approx(rows_of(out)[3]["yaw_rate_max_rad_s"], rel=1e-6)


def test_sweep_case_draws_and_records_a_steady_turn_and_draws_a_lap(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hstv_hil.cli import main

    turns, laps = tmp_path / "turns.toml", tmp_path / "laps.toml"
    turns.write_text(
        'metrics = ["k_actual_1_m", "speed_m_s"]\n'
        '[case]\nkind = "steady-turn"\ngyro = false\nduration_s = 4.0\nengine_rpm = 1700.0\n'
        '[[vary]]\nname = "k_req_1_m"\nvalues = [0.008]\n'
    )
    laps.write_text(
        'metrics = ["lap_time_s"]\n[case]\nkind = "lap"\ncourse = "slalom"\n'
        '[[vary]]\nname = "speed_kmh"\nvalues = [25.0]\n'
    )
    for spec_file in (turns, laps):
        out = tmp_path / spec_file.stem
        assert main(["sweep", str(spec_file), "--workers", "1", "--out", str(out)]) == 0
    png, csv = tmp_path / "turn.png", tmp_path / "turn.csv"
    args = ["sweep", "case", str(tmp_path / "turns"), "0", "--plot", str(png), "--record", str(csv)]
    assert main(args) == 0
    recording = read_recording(csv)
    row = rows_of(tmp_path / "turns")[0]
    speed = np.hypot(recording.columns["vx_m_s"], recording.columns["vy_m_s"])[-100:]
    assert speed.mean() == pytest.approx(row["speed_m_s"], rel=1e-9)  # the row's last second
    lap_png = tmp_path / "lap.png"
    assert main(["sweep", "case", str(tmp_path / "laps"), "0", "--plot", str(lap_png)]) == 0
    assert png.stat().st_size > 20_000 and lap_png.stat().st_size > 10_000
    capsys.readouterr()
    assert main(["sweep", "case", str(tmp_path / "laps"), "0", "--record", str(csv)]) == 2
    assert "a lap case keeps its lap's path only" in capsys.readouterr().err


def rows_of(out: Path) -> dict[int, dict[str, Any]]:
    from hstv_hil.sweep.dataset import read_results

    return {r["index"]: r for r in read_results(out).to_pylist()}


def test_replicates_repeat_each_case_with_the_next_seeds() -> None:
    lap = {"kind": "lap", "course": "slalom", "seed": 7}
    s = parse_spec(
        {
            "case": lap,
            "design": {"replicates": 3},
            "cross": [{"name": "controller", "values": ["paper", "progressive"]}],
            "vary": [{"name": "speed_kmh", "values": [20.0, 25.0]}],
        },
        "",
        "r",
    )
    cases, layout = s.cases(), s.layout
    assert len(cases) == 12 and "seed" in s.inputs
    assert [c["seed"] for c in cases[:3]] == [7, 8, 9] and layout.replicates[:4] == [0, 1, 2, 0]
    assert layout.points == [0] * 6 + [1] * 6  # replicates and crossed cases share a point
    assert cases[0]["controller"] == cases[2]["controller"] != cases[3]["controller"]


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ({"design": {"replicates": 2}}, "a steady-turn case is deterministic"),
        ({"design": {"replicates": 0}}, "design.replicates = 0"),
        ({"timeout_s": -1}, "timeout_s = -1: seconds > 0"),
    ],
)
def test_replicates_and_timeouts_that_mean_nothing_are_refused(
    tables: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        spec(vary=[{"name": "engine_rpm", "values": [1500.0]}], **tables)


def test_replicates_refuse_a_seed_the_design_sets() -> None:
    with pytest.raises(ConfigError, match="replicates sets seed"):
        parse_spec(
            {
                "case": {"kind": "lap"},
                "design": {"replicates": 2},
                "vary": [{"name": "seed", "values": [1, 2]}],
            },
            "",
            "r",
        )


def test_a_case_runs_with_the_calibration_derived_from_its_own_vehicle() -> None:
    """calibration = "derived": derived from the case's vehicle with its overrides (no slip
    map, no file read); "": the one the files name (the shipped one, with its slip map)."""
    from hstv_hil.sweep.cases import run_case
    from hstv_hil.sweep.provenance import case_files

    s = spec(
        case={"kind": "steady-turn", "gear": "2", "engine_rpm": 1700.0, "gyro": False,
              "k_req_1_m": 0.01, "duration_s": 4.0},
        cross=[{"name": "calibration", "values": ["", "derived"]}],
        vary=[{"name": "vehicle.body.track_gauge_m", "values": [2.9]}],
    )  # fmt: skip
    named, derived = s.cases()
    assert "calibration" in case_files(named) and "calibration" not in case_files(derived)
    assert run_case(derived)["correction"] == 1.0  # no slip map
    assert run_case(named)["correction"] != 1.0
    with pytest.raises(ConfigError, match="calibration 'nope'"):
        spec(vary=[{"name": "calibration", "values": ["nope"]}])
