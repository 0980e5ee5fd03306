"""`hstv-hil race analysis-check`: the analysis's error rates by simulated studies made through
the Campaign API (a small grid here; the issue's 300-study figures are in docs/races.md)."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from hstv_hil.cli import main
from hstv_hil.config import ConfigError
from hstv_hil.race.check import Truth, run_check, verdict_failures


def test_no_true_difference_keeps_the_nominal_rate_under_interaction() -> None:
    """4 drivers, a driver x law SD of 0.8 s (what made the lap-level model claim half of
    the pairs), one DNF a study: the per-pair false-positive rate is the nominal 5 % within
    what 40 studies can tell, and the intervals cover the truth."""
    out = run_check(Truth(drivers=4, laps=3, interaction_sd=0.8, dnf=1), studies=40, seed=1)
    fpr, coverage = out["false_positive_rate"], out["coverage"]
    assert fpr["n"] == 120 and fpr["low"] <= 0.05 <= fpr["high"]
    assert coverage["low"] <= 0.95 <= coverage["high"]
    assert out["rating_false_positive_rate"]["low"] <= 0.05
    assert out["power"]["n"] == 0 and out["methods"] == {"paired t on stint means": 40}


def test_a_planted_difference_is_found_on_its_side() -> None:
    out = run_check(Truth(drivers=6, laps=3, interaction_sd=0.3, effect=1.5), studies=30, seed=2)
    assert out["power"]["n"] == 60 and out["power"]["rate"] > 0.8  # A-B and B-C
    assert out["false_positive_rate"]["n"] == 30  # A-C: no difference
    assert out["coverage"]["rate"] >= 0.85


def test_the_verdict_fails_past_the_targets() -> None:
    bad = {
        "false_positive_rate": {"rate": 0.22, "low": 0.18, "high": 0.26, "n": 900},
        "rating_false_positive_rate": {"rate": 0.05, "low": 0.04, "high": 0.06, "n": 900},
        "coverage": {"rate": 0.80, "low": 0.77, "high": 0.83, "n": 900},
    }
    failures = verdict_failures(bad)
    assert len(failures) == 2
    assert failures[0].startswith("false_positive_rate 0.220") and "<= 0.07" in failures[0]
    assert failures[1].startswith("coverage 0.800") and ">= 0.93" in failures[1]


def test_the_command_prints_json_and_refuses_a_study_of_nothing() -> None:
    out = io.StringIO()
    argv = ["race", "analysis-check", "--drivers", "3", "--laps", "2", "--studies", "5"]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main([*argv, "--json"])
    result = json.loads(out.getvalue())
    assert code == (1 if result["failures"] else 0)
    assert result["truth"]["drivers"] == 3 and result["studies"] == 5
    with pytest.raises(ConfigError, match="need >= 2"):
        Truth(drivers=1)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["race", "analysis-check", "--studies", "0"]) == 2
    assert "--studies 0: need at least 1" in err.getvalue()
