"""The report's statistics (checked by hand) and the HTML it writes."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest

from hstv_hil.cli import main
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.race.campaign import Campaign, Rating
from hstv_hil.race.stats import Estimate, rank_by_rating, rank_by_score, summarise
from tests.race.test_campaign import lap


def test_confidence_interval_by_hand() -> None:
    e = Estimate.of([1.0, 2.0, 3.0])  # sd 1, sem 1/sqrt(3), t(0.975, 2) = 4.3027
    assert e.mean == 2.0 and e.n == 3
    assert e.half_width == pytest.approx(4.3027 / 3**0.5, rel=1e-4)
    assert Estimate.of([5.0]).text() == "5.00 (n = 1)" and Estimate.of([]).text() == "-"


def campaign_with(tmp_path: Path, times: dict[str, list[float]], ratings: dict) -> Campaign:
    laws = [SteeringLaw(name=n) for n in ("linear", "progressive", "hard-link")]
    c = Campaign.create(tmp_path / "c.sqlite", course="slalom", laws=laws, laps=3, seed=1)
    for driver, per_letter in ratings.items():
        c.add_driver(driver)
        for letter, score in per_letter.items():
            stint = c.stint_id(driver, letter)
            for i, t in enumerate(times[letter]):
                c.record_lap(stint, lap(i + 1, t))
            c.rate(stint, Rating(score, score, score))
    return c


def test_ranking_says_when_laws_cannot_be_separated(tmp_path: Path) -> None:
    times = {"A": [30.0, 30.2, 29.9], "B": [30.1, 30.0, 30.2], "C": [35.0, 35.3, 34.8]}
    ratings = {
        "anna": {"A": 8, "B": 8, "C": 3},
        "ben": {"A": 7, "B": 8, "C": 2},
        "chen": {"A": 9, "B": 8, "C": 3},
    }
    with campaign_with(tmp_path, times, ratings) as c:
        laws = summarise(c)
        score = rank_by_score(laws)
        assert [p.letter for p in score][2] == "C"
        assert score[0].versus_next.startswith("not separated")  # A vs B: 0.03 s apart
        assert score[1].versus_next.startswith("faster than C")
        rating = rank_by_rating(laws)
        assert rating[-1].letter == "C" and rating[1].versus_next.startswith("rated higher")
        assert rating[0].versus_next.startswith("not separated")  # A 8.0 vs B 8.0
        assert rating[0].value.n == 3


def test_one_value_each_is_never_separated(tmp_path: Path) -> None:
    times = {"A": [30.0], "B": [40.0], "C": [50.0]}
    with campaign_with(tmp_path, times, {"anna": {"A": 9, "B": 5, "C": 1}}) as c:
        places = rank_by_score(summarise(c))
        assert all("too few values" in p.versus_next for p in places[:-1])


def auto_campaign(tmp_path: Path) -> Path:
    """A campaign the automatic driver has driven: 2 laws x 2 laps of the slalom."""
    path = tmp_path / "c.sqlite"
    argv = ["race", "run", "--course", "slalom", "--laws", "linear,hard-link", "--laps", "2"]
    assert main([*argv, "--campaign", str(path), "--seed", "9"]) == 0
    return path


def test_report_html_has_every_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = auto_campaign(tmp_path)
    with Campaign.open(path) as c:  # two people rate what the automatic driver drove
        for driver, scores in (("anna", (6, 4)), ("ben", (7, 5))):
            c.add_driver(driver)
            for letter, score in zip("AB", scores, strict=True):
                c.rate(c.stint_id(driver, letter), Rating(score, score, score, "ok"))
    out = tmp_path / "report.html"
    assert main(["race", "report", str(path), "--out", str(out)]) == 0
    page = out.read_text()
    images = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', page)
    assert [a for a, _ in images] == [
        "ratings",
        "lap times",
        "penalties",
        "handling measures",
        "paths",
    ]
    for _, data in images:
        assert base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Laws (unblinded)" in page and "hard-link" in page and "linear" in page
    assert page.count("<tr>") > 8  # laws, rankings, every lap
    assert "against the next" in page


def test_people_and_the_automatic_driver_are_ranked_apart(tmp_path: Path) -> None:
    path = auto_campaign(tmp_path)
    with Campaign.open(path) as c:
        c.add_driver("anna")
        for letter, t in (("A", 40.0), ("B", 41.0)):
            stint = c.stint_id("anna", letter)
            c.record_lap(stint, lap(1, t))
            c.record_lap(stint, lap(2, t + 0.5))
    out = tmp_path / "r.html"
    assert main(["race", "report", str(path), "--out", str(out)]) == 0
    page = out.read_text()
    assert "Objective, people (anna)" in page and "Objective, the automatic driver (auto)" in page
    people = page.split("Objective, people (anna)")[1].split("</table>")[0]
    assert "42.75 ± " in people  # anna's A: (40 + 40.5) / 2 + 2.5 s penalties a lap
