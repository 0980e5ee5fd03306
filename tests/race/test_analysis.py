"""Analysis by driver on SYNTHETIC studies (laps and ratings made up here through the
Campaign API, with known true differences): stint means paired over drivers, the CIs cover
the truth, and the words follow the CI and the smallest difference of interest; DNFs are
left out of the lap times and counted; the automatic driver is paired by lap, gets no words
on few laps, and is never pooled with people."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.control.laws import SteeringLaw
from hstv_hil.race.analysis import (
    PAIRED_DRIVERS,
    PAIRED_LAPS,
    Measure,
    analyse,
    completion,
    study,
    verdict,
)
from hstv_hil.race.campaign import Campaign, Rating
from hstv_hil.race.measures import HandlingMeasures
from hstv_hil.race.timing import LapResult

LAWS = [SteeringLaw(name="linear"), SteeringLaw(name="progressive"), SteeringLaw(name="hard-link")]
# the synthetic truth, per letter: lap time + penalties and the overall rating
TRUE_SCORE = {"A": 30.0, "B": 31.0, "C": 30.05}
TRUE_RATING = {"A": 7, "B": 5, "C": 7}


def synthetic_lap(n: int, total: float) -> LapResult:
    return LapResult(
        lap=n,
        finished=True,
        lap_time_s=total,
        splits_s=(),
        cones_hit=0,
        gates_missed=0,
        missed=(),
        off_course_s=0.0,
        penalty_s=0.0,
        measures=HandlingMeasures(0.3, 0.8, 10.0, 20.0, 1.5, 30.0),
        path_x_m=(0.0,),
        path_y_m=(0.0,),
    )


def synthetic_study(
    path: Path, people: int, automatic: bool = False, laps: int = 3, dnf: str = ""
) -> Campaign:
    """``dnf``: this letter's 2nd lap of the first driver is not finished (120 s)."""
    rng = np.random.default_rng(5)
    c = Campaign.create(path, course="slalom", laws=LAWS, laps=laps, seed=3)
    names = [f"driver {i}" for i in range(people)] + (["auto"] if automatic else [])
    for name in names:
        auto = name == "auto"
        c.add_driver(name, automatic=auto)
        offset = 0.0 if auto else rng.normal(0.0, 2.0)  # drivers differ a lot
        taste = 0 if auto else int(rng.integers(-1, 2))
        for letter in c.order(name):
            stint = c.stint_id(name, letter)
            for k in range(1, laps + 1):
                noise = rng.normal(0.0, 0.05 if auto else 0.1)
                lap = synthetic_lap(k, TRUE_SCORE[letter] + offset + noise)
                if name == "driver 0" and letter == dnf and k == 2:
                    lap = dataclasses.replace(lap, finished=False, lap_time_s=120.0)
                c.record_lap(stint, lap)
            if not auto:
                r = TRUE_RATING[letter] + taste
                c.rate(stint, Rating(r, r + int(rng.integers(0, 2)), r, ""))
    return c


def test_verdict_words_need_the_ci_beyond_the_smallest_difference() -> None:
    assert verdict("A", "B", -1.3, -0.7, 0.2, True) == "A faster than B (by more than 0.2)"
    assert verdict("A", "B", 0.7, 1.3, 0.2, True) == "B faster than A (by more than 0.2)"
    assert verdict("A", "B", -0.1, 0.15, 0.2, True).startswith("A and B equivalent")
    assert "undecided" in verdict("A", "B", -0.5, -0.05, 0.2, True)  # excludes 0, not 0.2
    assert verdict("A", "B", -0.5, 0.4, 0.2, True) == "A and B not separated"
    assert verdict("A", "B", 1.5, 2.5, 1.0, False) == "A better than B (by more than 1)"


def test_six_people_stint_means_cover_the_truth_and_words_follow(tmp_path: Path) -> None:
    with synthetic_study(tmp_path / "s.sqlite", people=6) as c:
        measures = {m.measure.name: m for m in study(c, automatic=False)}
        score = measures["lap time + penalties"]
        assert score.method == PAIRED_DRIVERS and score.drivers == 6
        assert "drivers - 1 df" in score.why
        laws = {letter: law.name for letter, law in c.laws.items()}
    by_pair = {(x.a, x.b): x for x in score.contrasts}
    for (a, b), x in by_pair.items():
        truth = TRUE_SCORE[a] - TRUE_SCORE[b]
        assert x.low <= truth <= x.high and x.n == 6, (a, b, x)
    ab, ac = by_pair[("A", "B")], by_pair[("A", "C")]
    assert ab.verdict == "A faster than B (by more than 0.2)"
    assert ac.verdict.startswith("A and C equivalent")  # 0.05 s apart, CI within +-0.2 s
    overall = measures["rating: overall"]
    assert overall.method == PAIRED_DRIVERS
    o = {(x.a, x.b): x for x in overall.contrasts}
    assert o[("A", "B")].verdict == "A better than B (by more than 1)"
    assert "Friedman, 6 drivers, 3 laws" in overall.nonparametric
    assert sorted(laws) == ["A", "B", "C"]


def test_the_interval_is_the_paired_t_of_the_stint_means(tmp_path: Path) -> None:
    """Recomputed here from the laps: each driver's mean per law, t with drivers - 1 df."""
    from scipy import stats

    with synthetic_study(tmp_path / "s.sqlite", people=3) as c:
        score = study(c, automatic=False)[0]
        means = {
            (st.driver, st.letter): np.mean([lap.total_s for lap in st.laps]) for st in c.stints()
        }
    x = {(x.a, x.b): x for x in score.contrasts}[("A", "B")]
    d = np.array([means[(f"driver {i}", "A")] - means[(f"driver {i}", "B")] for i in range(3)])
    half = stats.t.ppf(0.975, 2) * d.std(ddof=1) / np.sqrt(3)
    assert (x.low, x.high) == pytest.approx((d.mean() - half, d.mean() + half), rel=1e-12)
    assert x.verdict == "A faster than B (by more than 0.2)"


def test_a_dnf_is_left_out_of_the_lap_times_and_counted(tmp_path: Path) -> None:
    """One DNF lap (120 s) among 30 s laps would drag its stint mean by 30 s; left out, the
    planted 1 s difference stays separated, and completion names it."""
    with synthetic_study(tmp_path / "s.sqlite", people=6, dnf="A") as c:
        score = study(c, automatic=False)[0]
        done = {x.law: x for x in completion(c, automatic=False)}
    x = {(x.a, x.b): x for x in score.contrasts}[("A", "B")]
    assert x.low <= -1.0 <= x.high and x.verdict == "A faster than B (by more than 0.2)"
    assert done["A"].laps == 18 and done["A"].finished == 17
    assert done["A"].dnfs == (("driver 0", 2),) and done["B"].dnfs == ()


def test_the_automatic_driver_is_paired_by_lap_and_never_pooled(tmp_path: Path) -> None:
    with synthetic_study(tmp_path / "s.sqlite", people=4, automatic=True, laps=5) as c:
        auto = study(c, automatic=True)
        people = study(c, automatic=False)
    assert len(auto) == 1 and auto[0].method == PAIRED_LAPS and auto[0].drivers == 1
    assert people[0].drivers == 4 and people[0].method == PAIRED_DRIVERS
    x = {(x.a, x.b): x for x in auto[0].contrasts}[("A", "B")]
    assert x.low <= -1.0 <= x.high and "faster" in x.verdict


def test_the_automatic_driver_on_few_laps_gets_no_verdict_words(tmp_path: Path) -> None:
    with synthetic_study(tmp_path / "s.sqlite", people=0, automatic=True, laps=2) as c:
        (auto,) = study(c, automatic=True)
    assert "fewer than 5 laps a law: no verdict words" in auto.why
    assert all(x.verdict.endswith("too few laps to say") for x in auto.contrasts)


def test_too_little_data_is_said_not_guessed() -> None:
    m = Measure("x", "s", True, 0.2)
    assert analyse({}, m).method == "none"
    one = analyse({"anna": {"A": [1.0], "B": [2.0]}}, m)
    assert one.method == "none" and "one driver" in one.why
    assert dataclasses.asdict(one)["contrasts"] == []
    with pytest.raises(KeyError):
        analyse({"anna": {"A": [1.0]}}, m).means["B"]
    # two drivers on different pairs of laws: pairs of one or none, no interval, no words
    two = analyse({"anna": {"A": [1.0], "B": [2.0]}, "ben": {"A": [1.5], "C": [1.0]}}, m)
    by_pair = {(x.a, x.b): x for x in two.contrasts}
    assert by_pair[("A", "B")].n == 1 and by_pair[("A", "B")].verdict == "A vs B: too few data"
    assert by_pair[("B", "C")].verdict == "B vs C: no driver drove both"


def test_the_report_of_a_synthetic_six_driver_study(tmp_path: Path) -> None:
    """SYNTHETIC data (made up above): the report shows the paired tables with CIs, the
    equivalence and the "faster" wording, and the Williams orders."""
    from hstv_hil.race.report import write_report

    out = tmp_path / "study.html"
    with synthetic_study(tmp_path / "s.sqlite", people=6) as c:
        write_report(c, out)
        orders = [" ".join(c.order(f"driver {i}")) for i in range(6)]
    page = out.read_text()
    people = page.split("<h3>People (")[1]
    assert people.count(": paired t on stint means</h4>") == 5  # the score and the 4 ratings
    assert "<h4>Completion (DNF laps are not in the lap times above)</h4>" in people
    assert "A faster than B (by more than 0.2)" in people
    assert "A and C equivalent (differ by less than 0.2)" in people
    assert "A better than B (by more than 1)" in people
    assert "Friedman, 6 drivers, 3 laws" in people
    assert all(order in page for order in orders) and len(set(orders)) == 6
