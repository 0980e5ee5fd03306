"""Stage 1 on every shipped scenario and both shipped vehicles: the real-time plant against a
tight Radau reference, a tolerance ladder, and the mirror image (issue 12's targets)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.config import shipped
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.verify.stage1 import mirrored, normalised_error


def test_normalised_error_definition() -> None:
    ref = np.array([1.0, 3.0, -1.0])  # range 4
    assert normalised_error(ref + np.array([0.0, 0.4, 0.0]), ref, 0.1) == pytest.approx(0.1)
    flat = np.full(3, 5.0)  # a signal that does not move is divided by the floor, not by ~0
    assert normalised_error(flat + 0.01, flat, 0.1) == pytest.approx(0.1)


def test_mirrored_scenario_turns_the_other_way() -> None:
    sc = load_scenario("s-manoeuvre")
    m = mirrored(sc)
    assert sc.channels.pump_h is not None and m.channels.pump_h is not None
    assert m.channels.pump_h.value == tuple(-v for v in sc.channels.pump_h.value)
    assert m.channels.speed_kmh == sc.channels.speed_kmh


#: Targets missed today (the closing note of issue 24), each with what bounds it: on the
#: 18 t pivot turn the ladder's two loosest rungs tie (2.0e-4 at rtol 1e-2, 2.3e-4 at 1e-3,
#: both taking one sub-step a tick where the error builds). The test insists they are still
#: missed, so that a fix removes them from here.
KNOWN_MISSES = {("hstv-18t", "pivot-turn"): {"convergence_monotone": 1e-3}}


@pytest.fixture(scope="module", params=["hstv-18t", "hstv-32t"])
def stage1_all(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    out = tmp_path_factory.mktemp(f"stage1-{request.param}")
    argv = ["verify", "stage1", "--all", "--vehicle", request.param, "--json"]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main([*argv, "--plot-dir", str(out), "--workers", "2"])
    result: dict = json.loads(printed.getvalue())  # type: ignore[type-arg]
    result["plot_dir"] = out
    result["exit_code"] = code
    return result


def test_every_scenario_meets_the_targets_on_both_vehicles(stage1_all: dict) -> None:  # type: ignore[type-arg]
    r = stage1_all
    names = {row["scenario"] for row in r["scenarios"]}
    assert names == set(shipped("scenarios"))
    missed_known = False
    for row in r["scenarios"]:
        known = KNOWN_MISSES.get((r["vehicle"], row["scenario"]), {})
        missed = {k for k, ok in row["targets_met"].items() if not ok}
        assert missed == set(known), (row["scenario"], missed)
        for key, bound in known.items():  # the ladder's worst error stays below the bound
            assert key == "convergence_monotone", key
            assert max(row["ladder_rel_err"]) <= bound, (row["scenario"], row["ladder_rel_err"])
            missed_known = True
    # the command's verdict is the rows' verdict: exit 1 and the missed target named
    assert r["exit_code"] == (1 if missed_known else 0)
    assert set(r["targets_missed"]) == ({"convergence_monotone"} if missed_known else set())
    assert r["worst_rel_err"] <= 0.01
    assert r["worst_pressure_rel_err"] <= 0.02
    assert r["pressure_min_pa"] >= 0.0
    assert r["pressure_over_relief_max_pa"] <= r["relief_override_pa"]
    assert r["mirror_max_rel_diff"] <= 1e-9
    assert r["cap_hit_ticks"] == 0
    for row in r["scenarios"]:
        png = Path(r["plot_dir"]) / f"stage1-{row['scenario']}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_stiff_cases_are_really_stiff(stage1_all: dict) -> None:  # type: ignore[type-arg]
    """The stiff scenarios do what they are named for: the lines reach the relief valve and
    the integrator takes sub-steps there (a check that cannot pass on a gentle case)."""
    rows = {row["scenario"]: row for row in stage1_all["scenarios"]}
    relief = stage1_all["relief_pressure_pa"]
    for name in ("bang-bang-steer", "pivot-breakaway", "brake-full-pump"):
        assert rows[name]["pressure_max_reference_pa"] > relief, name
        assert rows[name]["substeps_max_per_tick"] >= 10, name
    assert rows["brake-full-pump"]["engine_stalls"] == 1  # dragged down, it stalls
    # the mirror comparison compares turning runs, not two straight ones: a turning run equal
    # to the negated mirror run within 1e-9 really was mirrored
    for name in ("s-manoeuvre", "bang-bang-steer", "pivot-turn-steering", "step-steer-wheel"):
        assert rows[name]["yaw_rate_peak_rad_s"] > 0.1, name
        assert rows[name]["mirror_rel_diff"] <= 1e-9, name


def test_one_worker_gives_the_figures_two_workers_gave(stage1_all: dict) -> None:  # type: ignore[type-arg]
    """The executor changes where a case runs, not its result: the shortest scenario again,
    serially here, gives the same row as the --workers 2 run."""
    from hstv_hil.closedloop import controller_on
    from hstv_hil.model.params import load_vehicle
    from hstv_hil.verify.stage1 import run_all

    vehicle = load_vehicle(stage1_all["vehicle"])
    config, cal = controller_on(vehicle, "paper")
    (serial,) = run_all(vehicle, ["step-steer-wheel"], config, cal, workers=1)
    (row,) = [dict(r) for r in stage1_all["scenarios"] if r["scenario"] == "step-steer-wheel"]
    again = serial.row()
    again.pop("_evals")
    again = json.loads(json.dumps(again))
    assert again.pop("wall_s") and row.pop("wall_s")  # the one thing that may differ
    assert again == row
