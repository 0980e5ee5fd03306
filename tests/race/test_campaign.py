"""Campaign store: blind letters, per-driver order, resuming, and surviving a kill."""

from __future__ import annotations

import dataclasses
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from hstv_hil.config import ConfigError
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.race.campaign import Campaign, Rating
from hstv_hil.race.measures import HandlingMeasures
from hstv_hil.race.timing import LapResult

LAWS = [SteeringLaw(name="linear"), SteeringLaw(name="progressive"), SteeringLaw(name="hard-link")]


def lap(n: int, time_s: float = 30.0) -> LapResult:
    return LapResult(
        lap=n,
        finished=True,
        lap_time_s=time_s,
        splits_s=(12.0,),
        cones_hit=1,
        gates_missed=0,
        missed=(),
        off_course_s=0.5,
        penalty_s=2.5,
        measures=HandlingMeasures(0.5, 1.0, 20.0, 30.0, 2.0, 25.0),
        path_x_m=(0.0, 1.0),
        path_y_m=(0.0, 0.5),
    )


def test_letters_hide_the_order_and_each_driver_has_an_order(tmp_path: Path) -> None:
    mappings, orders = set(), set()
    for seed in range(8):
        with Campaign.create(
            tmp_path / f"c{seed}.sqlite", course="slalom", laws=LAWS, laps=2, seed=seed
        ) as c:
            assert sorted(c.laws) == ["A", "B", "C"]
            assert set(c.laws.values()) == set(LAWS)
            mappings.add(tuple(c.laws[k].name for k in "ABC"))
            for d in ("anna", "ben", "chen", "dana"):
                c.add_driver(d)
            orders.update(tuple(c.order(d)) for d in ("anna", "ben", "chen", "dana"))
            assert c.order("anna") == c.order("anna")  # stable
    assert len(mappings) > 1 and len(orders) > 1  # neither follows the order given


def test_stints_resume_and_need_a_rating(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    with Campaign.create(path, course="slalom", laws=LAWS, laps=2, seed=1) as c:
        c.add_driver("anna")
        first = c.order("anna")[0]
        assert c.next_stint("anna") == (first, 1)
        stint = c.stint_id("anna", first)
        c.record_lap(stint, lap(1))
        assert c.next_stint("anna") == (first, 2)
        c.record_lap(stint, lap(2))
        assert c.next_stint("anna") == (first, 3)  # laps done, rating missing
        c.rate(stint, Rating(7, 8, 6, "twitchy at the centre"))
        assert c.next_stint("anna") == (c.order("anna")[1], 1)
    with Campaign.open(path) as c:
        (s,) = c.stints("anna")
        assert [x.lap for x in s.laps] == [1, 2] and s.laps[0] == lap(1)
        assert s.rating == Rating(7, 8, 6, "twitchy at the centre")


def test_bad_input_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="from 1 to 10"):
        Rating(0, 5, 5)
    with pytest.raises(ConfigError, match="twice"):
        Campaign.create(tmp_path / "x.sqlite", course="slalom", laws=LAWS[:1] * 2, laps=1)
    (tmp_path / "junk.sqlite").write_text("not a database")
    with pytest.raises(ConfigError, match="not a race campaign"):
        Campaign.open(tmp_path / "junk.sqlite")
    with pytest.raises(ConfigError, match="no such campaign"):
        Campaign.open(tmp_path / "missing.sqlite")
    c = Campaign.create(tmp_path / "c.sqlite", course="slalom", laws=LAWS, laps=1)
    with c, pytest.raises(ConfigError, match="empty"):
        c.add_driver("  ")


KILLED_MID_STINT = """
import os, signal, sys
from pathlib import Path
sys.path.insert(0, {root!r})
from tests.race.test_campaign import LAWS, lap
from hstv_hil.race.campaign import Campaign, Rating
c = Campaign.create(Path({path!r}), course="slalom", laws=LAWS, laps=3, seed=5)
c.add_driver("anna")
a = c.stint_id("anna", c.order("anna")[0])
for n in (1, 2, 3):
    c.record_lap(a, lap(n, 30.0 + n))
c.rate(a, Rating(6, 7, 5, "first"))
b = c.stint_id("anna", c.order("anna")[1])
c.record_lap(b, lap(1, 40.0))
print("ready", flush=True)
signal.pause()  # killed here, in the middle of the second stint
"""


def test_killed_mid_stint_reopens_with_every_finished_lap_and_rating(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    root = str(Path(__file__).resolve().parents[2])
    script = KILLED_MID_STINT.format(root=root, path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    assert sorted(os.listdir(tmp_path)) == ["c.sqlite"]  # one file, no journal left behind
    with Campaign.open(path) as c:
        first, second = c.stints("anna")
        assert [x.lap_time_s for x in first.laps] == [31.0, 32.0, 33.0]
        assert first.rating == Rating(6, 7, 5, "first")
        assert [x.lap_time_s for x in second.laps] == [40.0] and second.rating is None
        assert c.next_stint("anna") == (second.letter, 2)  # the stint goes on at lap 2


def test_cli_race_killed_mid_stint_resumes(tmp_path: Path) -> None:
    """The headless runner, SIGKILLed while driving its second stint: every lap it reported
    is in the file, and a second run drives only what is missing."""
    path = tmp_path / "c.sqlite"
    cmd = [
        sys.executable,
        "-m",
        "hstv_hil.cli",
        "race",
        "run",
        "--course",
        "slalom",
        "--laws",
        "linear,progressive",
        "--laps",
        "2",
        "--campaign",
        str(path),
        "--seed",
        "3",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    reported = []
    while len(reported) < 3:  # both laps of the first stint, the first of the second
        line = proc.stderr.readline()
        assert line, "the run ended before its third lap"
        if "] lap " in line:
            reported.append(line)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    with Campaign.open(path) as c:
        stints = c.stints("auto")
        assert [len(s.laps) for s in stints] == [2, 1]
        times = [round(x.lap_time_s, 2) for s in stints for x in s.laps]
    assert all(f"{t:.2f} s" in line for t, line in zip(times, reported, strict=True))
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stderr.count("] lap ") == 1  # only the missing lap was driven
    # a campaign file is blind: its letters only, here as in the table and the JSON
    assert all(line.startswith(("[A] lap", "[B] lap")) for line in reported)
    assert "linear" not in done.stdout + done.stderr and "progressive" not in done.stdout
    with Campaign.open(path) as c:
        assert [len(s.laps) for s in c.stints("auto")] == [2, 2]
        assert [round(x.lap_time_s, 2) for s in c.stints("auto") for x in s.laps][:3] == times


def test_file_is_plain_sqlite(tmp_path: Path) -> None:
    with Campaign.create(tmp_path / "c.sqlite", course="slalom", laws=LAWS, laps=1) as c:
        c.add_driver("anna")
        c.record_lap(c.stint_id("anna", "A"), lap(1))
    db = sqlite3.connect(tmp_path / "c.sqlite")
    assert db.execute("SELECT count(*) FROM laps").fetchone() == (1,)
    assert db.execute("SELECT value FROM meta WHERE key = 'course'").fetchone() == ("slalom",)


def test_the_campaign_keeps_its_own_copy_of_the_course(tmp_path: Path) -> None:
    course_file = tmp_path / "mine.toml"
    text = (
        'name = "mine"\nsegments = [{ straight_m = 100.0 }]\n'
        'gates = [{ kind = "start", at_m = 10.0 }, { kind = "finish", at_m = 90.0 }]\n'
    )
    course_file.write_text(text)
    with Campaign.create(tmp_path / "c.sqlite", course=str(course_file), laws=LAWS, laps=1):
        pass
    course_file.write_text(text.replace("at_m = 90.0", "at_m = 50.0"))  # edited later
    course_file.rename(tmp_path / "moved.toml")
    with Campaign.open(tmp_path / "c.sqlite") as c:
        assert [g.at_m for g in c.course().gates] == [10.0, 90.0]


def test_a_person_cannot_take_the_automatic_drivers_name(tmp_path: Path) -> None:
    with Campaign.create(tmp_path / "c.sqlite", course="slalom", laws=LAWS, laps=1) as c:
        c.add_driver("auto", automatic=True)
        with pytest.raises(ConfigError, match="automatic driver's"):
            c.add_driver("auto")
        c.add_driver("auto", automatic=True)  # the same again is fine


def test_the_campaign_keeps_the_controller_and_vehicle_it_began_with(tmp_path: Path) -> None:
    shipped = Path(__file__).resolve().parents[2] / "configs"
    controller = tmp_path / "ctl.toml"
    controller.write_text((shipped / "controller" / "paper.toml").read_text())
    vehicle = tmp_path / "veh.toml"
    vehicle.write_text((shipped / "vehicle" / "hstv-18t.toml").read_text())
    with Campaign.create(
        tmp_path / "c.sqlite",
        course="slalom",
        laws=LAWS,
        laps=1,
        controller=str(controller),
        vehicle=str(vehicle),
    ) as c:
        before = c.controller(), c.vehicle()
    controller.write_text("this file is gone")  # retuned (here: broken) after the campaign began
    vehicle.unlink()
    with Campaign.open(tmp_path / "c.sqlite") as c:
        assert (c.controller(), c.vehicle()) == before
        assert c.vehicle().body.mass_kg == 18700.0


def test_status_says_who_has_driven_what(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hstv_hil.cli import main

    path = tmp_path / "c.sqlite"
    with Campaign.create(path, course="slalom", laws=LAWS, laps=2, seed=1) as c:
        c.add_driver("anna")
        first = c.order("anna")[0]
        stint = c.stint_id("anna", first)
        c.record_lap(stint, lap(1))
        c.record_lap(stint, lap(2))
    assert main(["race", "status", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"1. law {first}: 2/2 laps, not rated" in out
    assert f"next: rate law {first}" in out
    rows = len(LAWS) if len(LAWS) % 2 == 0 else 2 * len(LAWS)  # the Williams design's rows
    assert f"warning: 1 people on a design of {rows} rows: not balanced" in out
    with Campaign.open(path) as c:
        for i in range(rows - 1):
            c.add_driver(f"driver {i}")
        assert c.balance() is None  # a multiple of the rows: balanced


def test_a_failed_creation_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import hstv_hil.race.campaign as campaign_module

    def broken() -> str:
        raise OSError("disk full")

    monkeypatch.setattr(campaign_module, "_now", broken)
    path = tmp_path / "c.sqlite"
    with pytest.raises(OSError, match="disk full"):
        Campaign.create(path, course="slalom", laws=LAWS, laps=1)
    assert not path.exists()
    monkeypatch.undo()
    Campaign.create(path, course="slalom", laws=LAWS, laps=1).close()  # a retry works


def test_a_file_made_before_restarts_were_kept_opens_and_gains_the_column(
    tmp_path: Path,
) -> None:
    path = tmp_path / "old.sqlite"
    with Campaign.create(path, course="slalom", laws=LAWS, laps=2, seed=1) as c:
        c.add_driver("anna")
        c.record_lap(c.stint_id("anna", "A"), lap(1))
    db = sqlite3.connect(path)
    db.execute("ALTER TABLE laps DROP COLUMN restarted")  # as such files were
    db.commit()
    db.close()
    with Campaign.open(path) as c:
        (stint,) = c.stints("anna")
        assert [x.restarted for x in stint.laps] == [False]
        c.record_lap(stint.id, dataclasses.replace(lap(2), finished=False, restarted=True))
        assert [x.restarted for x in c.stints("anna")[0].laps] == [False, True]
