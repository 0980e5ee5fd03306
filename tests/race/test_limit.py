"""The limit test: bisection brackets the threshold to the tolerance, the search bounds are
reported honestly (no limit below --low, capped at --high), and the limit depends on the law
(the automatic driver's lap time at the course's set speed did not)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from hstv_hil.cli import main
from hstv_hil.closedloop import controller_on
from hstv_hil.config import ConfigError, build
from hstv_hil.model.params import load_vehicle
from hstv_hil.race.campaign import parse_laws
from hstv_hil.race.driver import load_driver
from hstv_hil.race.limit import LimitSettings, law_limits
from hstv_hil.scenarios.course import load_course


def limits(laws: str, **settings: float) -> list:  # type: ignore[type-arg]
    v = load_vehicle("hstv-18t")
    config, cal = controller_on(v, "paper")
    named = {law.name: law for law in parse_laws(laws, config.law)}
    s = build(LimitSettings, {"seeds": 1, **settings})
    course = load_course("double-lane-change")
    return law_limits(v, config, cal, named, course, load_driver("auto"), s)


def test_bisection_brackets_the_limit_and_the_law_decides_it() -> None:
    found = {lim.law: lim for lim in limits("linear,progressive", low_kmh=20.0, high_kmh=45.0)}
    for lim in found.values():
        row = lim.to_json()
        assert row["tolerance_kmh"] == 0.5 and row["seeds"] == 1 and row["above_search"] == 0
        assert 20.0 < row["limit_kmh"] < 45.0 and row["limit_kmh_spread"] == 0.0  # type: ignore[operator]
        assert row["path_error_rms_m"] > 0.0 and row["peak_ay_m_s2"] > 0.5  # type: ignore[operator]
        seed = lim.seeds[0]
        clean = [v for v, ok in seed.tried if ok]
        unclean = [v for v, ok in seed.tried if not ok]
        assert seed.limit_kmh == max(clean)
        assert min(unclean) - max(clean) <= 0.5  # bracketed to the tolerance
        assert max(clean) < min(unclean)  # one threshold over the speeds tried
    a, b = (found[k].seeds[0].limit_kmh for k in ("linear", "progressive"))
    assert a is not None and b is not None
    assert abs(a - b) > 2 * 0.5, "the two laws' limits must differ by more than the tolerance"


def test_the_search_reports_its_bounds() -> None:
    (below,) = limits("linear", low_kmh=38.0, high_kmh=45.0)
    seed = below.seeds[0]
    assert seed.limit_kmh is None and seed.tried == ((38.0, False),)
    assert below.to_json()["limit_kmh"] is None
    (capped,) = limits("linear", low_kmh=15.0, high_kmh=25.0)
    seed = capped.seeds[0]
    assert seed.capped and seed.limit_kmh == 25.0 and [c for _, c in seed.tried] == [True, True]


def test_bad_requests_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match="must be above --low"):
        build(LimitSettings, {"low_kmh": 30.0, "high_kmh": 30.2})
    with pytest.raises(ConfigError, match="tolerance_kmh"):
        build(LimitSettings, {"tolerance_kmh": 2.0})
    assert main(["race", "limit", "--course", "circuit", "--laws", "linear"]) == 2


def test_a_campaign_keeps_its_drivers_parameters_and_limits_and_the_report_ranks_by_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hstv_hil.race.campaign import Campaign

    path = tmp_path / "c.sqlite"
    run = ["race", "run", "--course", "double-lane-change", "--laws", "linear,progressive"]
    assert main([*run, "--laps", "1", "--campaign", str(path), "--seed", "4"]) == 0
    capsys.readouterr()
    limit = ["race", "limit", "--campaign", str(path), "--seeds", "1", "--low", "25"]
    assert main([*limit, "--high", "40", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    with Campaign.open(path) as c:
        assert c.auto_driver("auto") == dataclasses.asdict(load_driver("auto"))
        stored = c.limits("auto")
        assert {r["letter"] for r in out["laws"].values()} == set(stored) == set(c.laws)
        best = max(stored, key=lambda k: stored[k]["limit_kmh"])  # type: ignore[arg-type, return-value]
        names = {k: law.name for k, law in c.laws.items()}
    assert out["ranking"][0] == names[best]
    report = tmp_path / "r.html"
    assert main(["race", "report", str(path), "--out", str(report)]) == 0
    page = report.read_text()
    table = page.split("limit speed, km/h")[1].split("</table>")[0]
    first = table.split("<tr><td>1</td>")[1].split("</tr>")[0]
    assert f"<td class=l>{best}</td>" in first and names[best] in first
    # another automatic driver under the same name: refused, its laps would not compare
    other = tmp_path / "other.toml"
    other.write_text('name = "auto"\nlookahead_s = 1.5\n')
    argv = ["race", "run", "--campaign", str(path), "--driver-config", str(other)]
    assert main(argv) == 2
    assert "drove this campaign with other parameters (lookahead_s 1.0 here, 1.5 now)" in (
        capsys.readouterr().err
    )


def test_a_course_the_vehicle_does_not_fit_gives_no_limit_and_says_why(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The lane change is sized for the 18 t vehicle (3.08 m wide): the 32 t one (3.41 m)
    hits cones even at the lowest speed; no law gets a place, and the reason is named."""
    argv = ["race", "limit", "--course", "double-lane-change", "--laws", "linear,hard-link"]
    assert main([*argv, "--vehicle", "hstv-32t", "--seeds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ranking"] == []
    for row in out["laws"].values():
        assert row["limit_kmh"] is None and row["runs"] == 1
        (why,) = row["no_limit"]
        assert why.startswith("not clean at 10 km/h:") and "cones hit" in why
