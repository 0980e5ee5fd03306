"""Generated inputs (verify/generate.py) and the random stage 1 on them: a sample of the same
generator that ``verify stage1 --random`` uses, drawn by hypothesis on every CI run, must
meet the plant's targets against Radau; a failing draw is written out and reproduces."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.verify.generate import VEHICLE_BOX, random_drive, random_vehicle, write_case
from hstv_hil.verify.stage1 import RandomCase, run_case


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=25, deadline=None)
def test_random_vehicles_stay_in_the_documented_box(seed: int) -> None:
    v = random_vehicle(seed)
    lo, hi = VEHICLE_BOX["mass_t"]
    assert lo * 1000 <= v.body.mass_kg <= hi * 1000
    lo, hi = VEHICLE_BOX["length_to_gauge"]
    assert lo <= v.body.track_base_m / v.body.track_gauge_m <= hi
    assert 4 <= v.body.road_wheels_per_side <= 8
    assert 3 <= len(v.transmission.forward_ratios) <= 7
    assert 30e6 <= v.hydrostatics.relief_pressure_pa <= 50e6
    assert 0.5 <= v.soil.mu_x_max <= 0.9 and 0.4 <= v.soil.mu_y_max <= 0.8
    drive = random_drive(seed, v)
    drive.check_gears(v)  # every gear it asks for exists on this vehicle
    assert drive.needs_controller


def test_a_draw_is_a_function_of_its_seed(tmp_path: Path) -> None:
    """Written out and read back, a drawn case is the same vehicle and the same drive."""
    v = random_vehicle(7)
    d = random_drive(7, v)
    assert random_vehicle(7) == v and random_drive(7, v) == d
    v_path, s_path = write_case(tmp_path, v, d)
    assert load_vehicle(str(v_path)) == v
    assert load_scenario(str(s_path)) == d


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_random_drives_on_random_vehicles_meet_the_plant_targets(seed: int) -> None:
    """The fast CI profile of ``verify stage1 --random``: 3 drives of 6 s on vehicles nobody
    here chose, fresh seeds on every run (hypothesis draws them), the plant against Radau
    with the real-time settings: a regression on an input nobody tried fails CI. Fresh draws
    can do so because all 200 of ``verify stage1 --random 200 --random-vehicles 20`` met
    these targets (docs/model.md; its one miss is the tolerance ladder, not checked here).
    The ladder has two rungs to keep it short."""
    row = run_case(RandomCase(seed, seed, None, "paper", 6.0), ladder=(1e-2, 1e-3)).row()
    assert row["cap_hit_ticks"] == 0, row
    assert max(row["vx_rel_err"], row["vy_rel_err"], row["wz_rel_err"]) <= 0.01, row
    assert max(row["p_pr_rel_err"], row["p_ret_rel_err"]) <= 0.02, row
    assert row["pressure_min_pa"] >= 0.0
    assert row["mirror_rel_diff"] <= 1e-9


def test_failing_cases_are_written_out_and_reproduce(tmp_path: Path) -> None:
    """``write_failures`` writes exactly the failing rows' cases, as TOML the commands it
    prints load (the verdict's exit 1 on a real miss: tests/verify/test_stage1.py)."""
    from hstv_hil.verify.stage1 import write_failures

    cases = [RandomCase(11, 5, None, "paper", 4.0), RandomCase(12, 6, None, "paper", 4.0)]
    rows: list[dict[str, object]] = [
        {"targets_met": {"worst_rel_err": True}},
        {"targets_met": {"worst_rel_err": False}},
    ]
    (command,) = write_failures(rows, cases, tmp_path)
    assert "random-6.toml" in command and "random-drive-12.toml" in command
    assert load_vehicle(str(tmp_path / "random-6.toml")) == random_vehicle(6)
    assert load_scenario(str(tmp_path / "random-drive-12.toml")) == cases[1].build()[1]
    assert not (tmp_path / "random-5.toml").exists()


def test_the_verdict_exits_1_naming_the_missed_target(capsys: pytest.CaptureFixture[str]) -> None:
    from hstv_hil.cli.batch import _stage1_verdict

    out: dict[str, object] = {"scenarios": []}
    checks = {"worst_rel_err": ("2.0e-02", False, "<= 0.01"), "cap_hit_ticks": (0, True, "0")}
    assert _stage1_verdict(out, checks, True, "t", 1e-8) == 1
    assert out["targets_missed"] == ["worst_rel_err"]
    assert "targets missed: worst_rel_err" in capsys.readouterr().err
    checks["worst_rel_err"] = ("1.0e-03", True, "<= 0.01")
    assert _stage1_verdict(out, checks, True, "t", 1e-8) == 0
