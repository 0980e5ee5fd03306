"""The report's statistics (checked by hand) and the HTML it writes."""

from __future__ import annotations

import base64
import math
import re
import shutil
from pathlib import Path

import pytest

from hstv_hil.cli import main
from hstv_hil.race.campaign import Campaign, Rating
from hstv_hil.race.stats import Estimate
from tests.race.test_campaign import lap


def test_confidence_interval_by_hand() -> None:
    e = Estimate.of([1.0, 2.0, 3.0])  # sd 1, sem 1/sqrt(3), t(0.975, 2) = 4.3027
    assert e.mean == 2.0 and e.n == 3
    assert e.half_width == pytest.approx(4.3027 / 3**0.5, rel=1e-4)
    one, none = Estimate.of([5.0]), Estimate.of([])
    assert one.n == 1 and math.isnan(one.half_width) and none.n == 0


@pytest.fixture(scope="module")
def driven(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A campaign the automatic driver has driven: 2 laws x 2 laps of the slalom (once for
    the module; each test works on its own copy)."""
    path = tmp_path_factory.mktemp("driven") / "c.sqlite"
    argv = ["race", "run", "--course", "slalom", "--laws", "linear,hard-link", "--laps", "2"]
    assert main([*argv, "--campaign", str(path), "--seed", "9"]) == 0
    return path


@pytest.fixture
def auto_campaign(driven: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "c.sqlite"
    shutil.copyfile(driven, copy)
    return copy


def test_report_html_has_every_plot(tmp_path: Path, auto_campaign: Path) -> None:
    path = auto_campaign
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
        "differences to the best law, people",
        "per driver, people",
        "differences to the best law, the automatic driver",
        "per driver, the automatic driver",
        "ratings",
        "lap times, the automatic driver",  # people's laps and its never in one figure
        "penalties, the automatic driver",
        "handling measures, the automatic driver",
        "paths, the automatic driver",
    ]
    for _, data in images:
        assert base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Laws (unblinded)" in page and "hard-link" in page and "linear" in page
    assert page.count("<tr>") > 8  # laws, orders, analysis, every lap
    assert "Analysis by driver" in page and "Orders" in page


def test_people_and_the_automatic_driver_are_analysed_apart(
    tmp_path: Path, auto_campaign: Path
) -> None:
    path = auto_campaign
    with Campaign.open(path) as c:
        c.add_driver("anna")
        for letter, t in (("A", 40.0), ("B", 41.0)):
            stint = c.stint_id("anna", letter)
            c.record_lap(stint, lap(1, t))
            c.record_lap(stint, lap(2, t + 0.5))
    out = tmp_path / "r.html"
    assert main(["race", "report", str(path), "--out", str(out)]) == 0
    page = out.read_text()
    people = page.split("<h3>People (D1)</h3>")[1].split("<h3>")[0]
    auto = page.split("<h3>The automatic driver (auto)</h3>")[1].split("<h2>")[0]
    assert "one driver: nothing to generalise" in people  # one person: no inference
    assert "paired by lap" in auto and "95 % CI" in auto  # the seeds paired lap by lap
    # 2 laps a law: the automatic driver's differences get no verdict words
    assert "too few laps to say" in auto and "faster than" not in auto
    figures = re.findall(r'<img alt="([^"]+)"', page)
    assert "lap times, people" in figures and "lap times, the automatic driver" in figures
    # pseudonyms unless --names; one person on a 2-row design: the balance said as it is
    assert "anna" not in page and "(pseudonyms; `race report --names`" in page
    assert "Warning: 1 people on a design of 2 rows: not balanced" in page
    assert main(["race", "report", str(path), "--out", str(out), "--names"]) == 0
    assert "<h3>People (anna)</h3>" in out.read_text()


def test_sesoi_is_checked(
    tmp_path: Path, auto_campaign: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = auto_campaign
    assert main(["race", "report", str(path), "--sesoi", "speed=1"]) == 2
    assert "the keys are score_s, rating" in capsys.readouterr().err
    out = tmp_path / "r.html"
    assert main(["race", "report", str(path), "--out", str(out), "--sesoi", "score_s=5"]) == 0
    assert "smallest difference of interest 5 s" in out.read_text()


def test_axes_show_a_meaningful_span() -> None:
    """5 ms of lap-time noise must not fill a panel: the axis spans at least 1 s."""
    from hstv_hil.race.report import _meaningful_span
    from hstv_hil.verify.plots import _pyplot

    plt = _pyplot()
    fig, (a, b, c) = plt.subplots(1, 3)
    a.plot([0, 1], [15.730, 15.735])
    _meaningful_span(a, [15.730, 15.735], "lap time, s")
    lo, hi = a.get_ylim()
    assert hi - lo >= 1.0 and lo <= 15.730 and hi >= 15.735
    _meaningful_span(b, [0.0, 0.3], "time off the course per lap, s")
    assert b.get_ylim()[0] >= -0.06  # a time is never shown below 0 (but a margin)
    c.plot([0, 1], [10.0, 30.0])
    before = c.get_ylim()
    _meaningful_span(c, [10.0, 30.0], "lap time, s")  # wide data keep their autoscale
    assert c.get_ylim() == before
    plt.close(fig)
