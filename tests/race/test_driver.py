"""The automatic driver and headless stints, checked against kinematics."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import pytest

from hstv_hil.cli import main
from hstv_hil.control.controller import load_controller
from hstv_hil.model.params import VehicleParams
from hstv_hil.race.campaign import law_label, parse_laws
from hstv_hil.race.driver import AutoDriver, AutoDriverConfig
from hstv_hil.race.runner import run_stint
from hstv_hil.scenarios.course import Course, CourseConfig, Gate, Segment, lay_out, load_course

QUIET = AutoDriverConfig(steering_noise_deg=0.0)


def ring(radius_m: float) -> Course:
    """A closed circle driven at 20 km/h in 2nd gear."""
    return lay_out(
        CourseConfig(
            name="ring",
            closed=True,
            gear="2",
            speed_kmh=20.0,
            segments=(Segment(arc_radius_m=radius_m, angle_deg=360.0),),
            gates=(Gate(kind="start-finish", at_m=120.0),),
        )
    )


def test_reaction_delay_and_steering_rate_limit() -> None:
    """3 m right of a straight lane: the wheel stays still for the 0.2 s delay, then turns
    left at 200 deg/s (2 deg a tick) until it reaches the pure-pursuit angle."""
    course = lay_out(
        CourseConfig(
            name="t",
            segments=(Segment(straight_m=200),),
            gates=(Gate(kind="start", at_m=1), Gate(kind="finish", at_m=150)),
        )
    )
    driver = AutoDriver(course, QUIET)
    angles = [driver.step(50.0, -3.0, 0.0, 7.0).steering_angle_deg for _ in range(60)]
    assert angles[:20] == [0.0] * 20
    lookahead = 8.0  # max(8 m, 1 s x 7 m/s)
    bearing = math.atan2(3.0, lookahead)
    target = 600.0 * 2 * math.sin(bearing) / math.hypot(3.0, lookahead)
    steps = [b - a for a, b in itertools.pairwise(angles[19:])]
    assert max(steps) == pytest.approx(2.0)
    assert angles[-1] == pytest.approx(target)


def test_steady_circle_matches_kinematics(vehicle: VehicleParams) -> None:
    """A closed 40 m circle at 20 km/h: lap time x mean speed = the length of the circle the
    centre drove (within its deviation from the lane centre, here a slightly wider circle:
    the law gives less curvature than the driver's ratio expects), the peak lateral
    acceleration ~ v^2 / R, and the centre stays within 0.5 m of the lane."""
    r = 40.0
    course = ring(r)
    config, cal = load_controller("paper")
    (_, second) = run_stint(vehicle, config, cal, config.law, course, 2, QUIET)
    v = second.measures.mean_speed_kmh / 3.6
    assert second.finished and second.penalty_s == 0.0
    deviation = second.measures.path_deviation_rms_m
    assert second.lap_time_s * v == pytest.approx(
        2 * math.pi * r, abs=2 * math.pi * (deviation + 0.05)
    )
    assert second.measures.lateral_accel_peak_m_s2 == pytest.approx(v * v / r, rel=0.15)
    assert second.measures.path_deviation_max_m < 0.5


def test_parse_laws_keeps_the_controllers_parameters() -> None:
    base = load_controller("paper")[0].law
    laws = parse_laws("linear, progressive:centre_to_lock_ratio=3,hard-link", base)
    assert [x.name for x in laws] == ["linear", "progressive", "hard-link"]
    assert laws[1].centre_to_lock_ratio == 3.0 and laws[1].k_max_1_m == base.k_max_1_m
    assert law_label(laws[1], base) == "progressive:centre_to_lock_ratio=3"


def test_race_run_json_prints_every_law(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "race",
        "run",
        "--course",
        "slalom",
        "--laws",
        "linear,progressive,hard-link",
        "--driver",
        "auto",
        "--laps",
        "2",
        "--json",
        "--seed",
        "11",
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert sorted(x["law"] for x in out["laws"]) == ["hard-link", "linear", "progressive"]
    course = load_course("slalom")
    start, finish = (g.at_m for g in course.gates if g.kind in ("start", "finish"))
    for law in out["laws"]:
        assert [lap["lap"] for lap in law["laps"]] == [1, 2]
        for lap in law["laps"]:
            m = lap["measures"]
            assert lap["finished"] and lap["total_s"] == lap["lap_time_s"] + lap["penalty_s"]
            # the distance driven from start to finish gate: the lane's, within what the
            # weave's deviation adds or cuts
            assert lap["lap_time_s"] * m["mean_speed_kmh"] / 3.6 == pytest.approx(
                finish - start, rel=0.03
            )
            assert len(lap["splits_s"]) == 1 and 0 < lap["splits_s"][0] < lap["lap_time_s"]
            assert 0 < m["path_deviation_rms_m"] <= m["path_deviation_max_m"] < 3.0
            assert m["lateral_accel_peak_m_s2"] > 0.5 and m["steering_rate_rms_deg_s"] > 1.0
    assert captured.err.count("] lap ") == 6  # progress, one line a lap


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--driver", "anna"], "people drive in the GUI"),
        (["--laws", "linear,spline"], "must be one of"),
        (["--laws", "progressive:centre_to_lock_ratio=x"], "is not a number"),
        (["--laws", "progressive:bogus=1"], "unknown key"),
        (["--course", "monza"], "no such file or shipped courses"),
    ],
)
def test_race_run_refuses_bad_input(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    base = {"--course": "slalom", "--laws": "linear", "--laps": "1"}
    base.update(dict(zip(argv[::2], argv[1::2], strict=True)))
    assert main(["race", "run", *[x for kv in base.items() for x in kv]]) == 2
    assert message in capsys.readouterr().err


def test_existing_campaign_refuses_other_settings(
    tmp_path: object, capsys: pytest.CaptureFixture[str]
) -> None:
    path = f"{tmp_path}/c.sqlite"
    assert (
        main(
            [
                "race",
                "run",
                "--course",
                "slalom",
                "--laws",
                "linear",
                "--laps",
                "1",
                "--campaign",
                path,
            ]
        )
        == 0
    )
    assert main(["race", "run", "--course", "circuit", "--campaign", path]) == 2
    assert "the campaign has --course slalom, not circuit" in capsys.readouterr().err


def test_learning_the_steering_ratio_follows_a_law_with_another_gain(
    vehicle: VehicleParams,
) -> None:
    """A linear law with half the curvature per degree (k_max 0.05 1/m): the driver that
    learns its ratio keeps closer to the lane on a 40 m circle than the one with the fixed
    ratio of the default law, which settles on a wider circle."""
    course = ring(40.0)
    config, cal = load_controller("paper")
    soft = dataclasses.replace(config.law, k_max_1_m=0.05)
    fixed = dataclasses.replace(QUIET, adapt_time_constant_s=0.0)
    deviation = {
        name: run_stint(vehicle, config, cal, soft, course, 2, driver)[1].measures
        for name, driver in (("fixed", fixed), ("learning", QUIET))
    }
    assert (
        deviation["learning"].path_deviation_rms_m < 0.5 * deviation["fixed"].path_deviation_rms_m
    )


def test_the_shipped_driver_file_is_the_documented_default() -> None:
    """configs/drivers/auto.toml documents every parameter; `race run` and `gui --drive auto`
    read it: it must say what the defaults say, or the two would drift apart."""
    from hstv_hil.race.driver import load_driver

    assert load_driver("auto") == AutoDriverConfig()
