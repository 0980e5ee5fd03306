"""The campaign's orders: a Williams design (every law in every position equally often, every
law followed by every other equally often), rows in arrival order, names matched as people
mean them, and files made before the design keep their orders."""

from __future__ import annotations

import itertools
import sqlite3
from collections import Counter
from pathlib import Path

import pytest

from hstv_hil.control.laws import SteeringLaw
from hstv_hil.race.campaign import Campaign
from hstv_hil.race.design import canonical_name, williams_rows

NAMES = ("linear", "progressive", "hard-link", "speed-limited")


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_williams_rows_are_balanced_for_position_and_carry_over(n: int) -> None:
    rows = williams_rows(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    repeat = len(rows) // n
    for row in rows:
        assert sorted(row) == list(range(n))
    for position in range(n):  # each law equally often in each position
        assert Counter(row[position] for row in rows) == {t: repeat for t in range(n)}
    pairs = Counter((a, b) for row in rows for a, b in itertools.pairwise(row))
    assert pairs == {(a, b): repeat for a in range(n) for b in range(n) if a != b}


def laws(n: int) -> list[SteeringLaw]:
    return [SteeringLaw(name=name) for name in NAMES[:n]]


def test_drivers_take_the_rows_in_arrival_order(tmp_path: Path) -> None:
    with Campaign.create(tmp_path / "c.sqlite", course="slalom", laws=laws(3), laps=1) as c:
        people = ["Zoe", "anna", "Ben", "chen", "Dana", "eve"]
        for name in people:
            c.add_driver(name)
        c.add_driver("auto", automatic=True)
        letters = sorted(c.laws)
        rows = williams_rows(3)
        for i, name in enumerate(people):  # arrival order, not alphabetical
            assert c.order(name) == [letters[t] for t in rows[i]]
        assert c.order("auto") == [letters[t] for t in rows[0]]  # counted apart from people
        firsts = Counter(c.order(name)[0] for name in people)
        assert firsts == {letter: 2 for letter in letters}  # 6 drivers: every law first twice
        assert len({tuple(c.order(name)) for name in people}) == 6


def test_names_are_matched_case_and_space_insensitively(tmp_path: Path) -> None:
    with Campaign.create(tmp_path / "c.sqlite", course="slalom", laws=laws(2), laps=1) as c:
        assert c.add_driver("  Anna   Berg ") == "Anna Berg"
        assert c.add_driver("anna berg") == "Anna Berg"
        assert c.add_driver("ANNA  BERG") == "Anna Berg"
        assert c.drivers() == ["Anna Berg"]
        assert c.order("anna berg") == c.order("Anna Berg")
    assert canonical_name("  A  b ") == "a b"


def test_a_campaign_made_before_the_design_keeps_its_orders(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    with Campaign.create(path, course="slalom", laws=laws(3), laps=1, seed=7) as c:
        c.add_driver("anna")
        new_order = c.order("anna")
    db = sqlite3.connect(path)
    db.execute("DELETE FROM meta WHERE key = 'orders'")  # as files of the previous version
    db.commit()
    db.close()
    with Campaign.open(path) as c:
        import random

        letters = sorted(c.laws)
        random.Random("7:anna").shuffle(letters)
        assert c.order("anna") == letters  # the per-name shuffle it was driven with
    assert sorted(new_order) == sorted(letters)


def test_practice_comes_first_for_people_only_and_is_never_compared(tmp_path: Path) -> None:
    from hstv_hil.race.campaign import PRACTICE

    path = tmp_path / "p.sqlite"
    with Campaign.create(path, course="slalom", laws=laws(2), laps=2, practice=True) as c:
        assert sorted(c.laws) == ["A", "B"] and c.practice_law == c.controller()[0].law
        c.add_driver("anna")
        c.add_driver("auto", automatic=True)
        assert c.next_stint("anna") == (PRACTICE, 1)
        assert c.next_stint("auto") == (c.order("auto")[0], 1)  # the model needs no practice
        stint = c.stint_id("anna", PRACTICE)
        from tests.race.test_campaign import lap

        c.record_lap(stint, lap(1))
        assert c.next_stint("anna") == (PRACTICE, 2)
        c.record_lap(stint, lap(2))
        assert c.next_stint("anna") == (c.order("anna")[0], 1)  # no rating asked
        assert c.stints("anna") == [] and len(c.stints("anna", practice=True)) == 1
    with Campaign.open(path) as c:
        assert c.settings.practice and PRACTICE not in c.laws


def test_practice_cannot_be_added_to_a_running_campaign(tmp_path: Path) -> None:
    from hstv_hil.config import ConfigError
    from hstv_hil.race.campaign import open_or_create

    path = tmp_path / "c.sqlite"
    Campaign.create(path, course="slalom", laws=laws(2), laps=1).close()
    with pytest.raises(ConfigError, match="has no practice stint"):
        open_or_create(path, course=None, laws=None, laps=None, controller=None, practice=True)
    open_or_create(path, course=None, laws=None, laps=None, controller=None).close()
