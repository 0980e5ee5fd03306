"""A race campaign: one SQLite file holding the course, the laws compared (behind letters),
the drivers, their stints, every lap and every rating.

Blind: the laws are shuffled onto letters A, B, C ... once, when the campaign is created;
each driver drives them in the order of a Williams design row (``race/design.py``), rows
given in the order drivers arrive (people and the automatic driver counted apart; campaigns
made before the design keep their per-name shuffle); screens and dialogs show only letters.
Driver names are matched case- and space-insensitively ("Anna" is "anna "). Nothing is lost
when the program dies: each lap and each rating is its own committed transaction (rollback
journal, ``synchronous = FULL``: after a crash the file holds every commit, in one file).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import random
import socket
import sqlite3
import string
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hstv_hil import __version__
from hstv_hil.closedloop import controller_on
from hstv_hil.config import ConfigError, build
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import ControllerConfig, load_controller_config
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.model.params import VehicleParams, load_vehicle
from hstv_hil.race.design import canonical_name, williams_rows
from hstv_hil.race.measures import HandlingMeasures
from hstv_hil.race.timing import LapResult
from hstv_hil.scenarios.course import Course, course_from_text, course_text

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS laws (letter TEXT PRIMARY KEY, law TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS drivers (
    name TEXT PRIMARY KEY, automatic INTEGER NOT NULL, created TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS stints (
    id INTEGER PRIMARY KEY, driver TEXT NOT NULL REFERENCES drivers(name),
    position INTEGER NOT NULL, letter TEXT NOT NULL REFERENCES laws(letter),
    started TEXT NOT NULL, UNIQUE (driver, letter));
CREATE TABLE IF NOT EXISTS laps (
    stint INTEGER NOT NULL REFERENCES stints(id), lap INTEGER NOT NULL,
    finished INTEGER NOT NULL, lap_time_s REAL NOT NULL, penalty_s REAL NOT NULL,
    total_s REAL NOT NULL, cones_hit INTEGER NOT NULL, gates_missed INTEGER NOT NULL,
    missed TEXT NOT NULL, off_course_s REAL NOT NULL, splits_s TEXT NOT NULL,
    path_deviation_rms_m REAL NOT NULL, path_deviation_max_m REAL NOT NULL,
    steering_reversals_per_min REAL NOT NULL, steering_rate_rms_deg_s REAL NOT NULL,
    lateral_accel_peak_m_s2 REAL NOT NULL, mean_speed_kmh REAL NOT NULL,
    path TEXT NOT NULL, recorded TEXT NOT NULL, restarted INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (stint, lap));
CREATE TABLE IF NOT EXISTS ratings (
    stint INTEGER PRIMARY KEY REFERENCES stints(id),
    controllability INTEGER NOT NULL CHECK (controllability BETWEEN 1 AND 10),
    predictability INTEGER NOT NULL CHECK (predictability BETWEEN 1 AND 10),
    effort INTEGER NOT NULL CHECK (effort BETWEEN 1 AND 10),
    comment TEXT NOT NULL, rated TEXT NOT NULL);
"""
#: which window drives for whom: one per driver (a second one would race the first for the
#: stint's rows, and lose a lap to an IntegrityError)
LOCKS = """CREATE TABLE IF NOT EXISTS locks (
    driver TEXT PRIMARY KEY, pid INTEGER NOT NULL, host TEXT NOT NULL, since TEXT NOT NULL)"""
MEASURES = tuple(f.name for f in dataclasses.fields(HandlingMeasures))
#: The practice stint's letter: the controller's own law, before a person's first rated
#: stint; unrated, never in the analysis (``Campaign.laws`` does not hold it).
PRACTICE = "P"
CRITERIA = ("controllability", "predictability", "effort")  # 10 = best (effort: effortless)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's: alive
        return True
    return True


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass(frozen=True)
class Rating:
    controllability: int
    predictability: int
    effort: int  # 10 = effortless
    comment: str = ""

    def __post_init__(self) -> None:
        for name in CRITERIA:
            v = getattr(self, name)
            if not (isinstance(v, int) and 1 <= v <= 10):
                raise ConfigError(f"{name} = {v!r}: must be a whole number from 1 to 10")

    @property
    def overall(self) -> float:
        return (self.controllability + self.predictability + self.effort) / 3


@dataclass(frozen=True)
class Stint:
    id: int
    driver: str
    position: int  # 1-based place in the driver's order
    letter: str
    laps: tuple[LapResult, ...]
    rating: Rating | None


@dataclass(frozen=True)
class Settings:
    course: str  # the name given; the layout is the copy in the file (Campaign.course)
    laps: int
    seed: int
    controller: str
    vehicle: str
    practice: bool = False  # people drive a practice stint first


class Campaign:
    def __init__(self, path: Path, db: sqlite3.Connection) -> None:
        self.path = path
        self._db = db
        meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
        self.settings = Settings(
            course=meta["course"],
            laps=int(meta["laps"]),
            seed=int(meta["seed"]),
            controller=meta["controller"],
            vehicle=meta["vehicle"],
            practice=meta.get("practice") == "1",
        )
        # files made before the design keep the per-name shuffle they were driven with
        self.williams_orders = meta.get("orders") == "williams"
        self._course_text = meta["course_toml"]
        self._configs = {
            k: json.loads(meta[k]) for k in ("controller_json", "calibration_json", "vehicle_json")
        }
        every = {
            letter: build(SteeringLaw, json.loads(law), f"{path}: law {letter}")
            for letter, law in db.execute("SELECT letter, law FROM laws ORDER BY letter")
        }
        self.practice_law = every.pop(PRACTICE, None)
        self.laws = every  # the laws compared

    # ---- opening ----
    @staticmethod
    def _configure(db: sqlite3.Connection) -> None:
        db.execute("PRAGMA synchronous = FULL")  # a commit is on the disk when it returns
        db.execute("PRAGMA foreign_keys = ON")
        db.execute(LOCKS)  # files made before the windows' locks get the table too
        columns = {row[1] for row in db.execute("PRAGMA table_info(laps)")}
        if columns and "restarted" not in columns:  # a file made before restarts were kept
            db.execute("ALTER TABLE laps ADD COLUMN restarted INTEGER NOT NULL DEFAULT 0")

    @classmethod
    def open(cls, path: Path) -> Campaign:
        if not path.exists():
            raise ConfigError(f"{path}: no such campaign file")
        db = sqlite3.connect(path, isolation_level=None)
        try:
            cls._configure(db)
            return cls(path, db)
        except sqlite3.DatabaseError as exc:
            db.close()
            raise ConfigError(f"{path}: not a race campaign ({exc})") from None
        except KeyError as exc:
            db.close()
            raise ConfigError(
                f"{path}: not a race campaign of this hstv-hil ({__version__}): its meta table "
                f"has no {exc}"
            ) from None

    @classmethod
    def create(
        cls,
        path: Path,
        *,
        course: str,
        laws: Sequence[SteeringLaw],
        laps: int,
        controller: str = "paper",
        vehicle: str = "hstv-18t",
        seed: int | None = None,
        calibration: str | None = None,
        practice: bool = False,
    ) -> Campaign:
        if path.exists():
            raise ConfigError(f"{path}: exists already (open it, or choose a new file)")
        check_laws(laws)
        text = course_text(course)
        params = load_vehicle(vehicle)
        config, cal = controller_on(params, controller, calibration)
        configs = {  # kept whole: retuning a config later changes nothing here
            "controller_json": json.dumps(dataclasses.asdict(config)),
            "calibration_json": json.dumps(dataclasses.asdict(cal)),
            "vehicle_json": json.dumps(dataclasses.asdict(params)),
        }
        if not 1 <= laps <= 100:
            raise ConfigError(f"laps = {laps}: must be 1 to 100")
        seed = random.SystemRandom().randrange(1 << 31) if seed is None else seed
        shuffled = list(laws)
        random.Random(seed).shuffle(shuffled)  # the letters say nothing of the order given
        db = sqlite3.connect(path, isolation_level=None)  # explicit transactions below
        try:
            cls._configure(db)
            db.executescript(SCHEMA)
            with _transaction(db):
                meta = {
                    "course": course,
                    "course_toml": text,
                    **configs,
                    "laps": str(laps),
                    "seed": str(seed),
                    "controller": controller,
                    "vehicle": vehicle,
                    "orders": "williams",
                    "practice": "1" if practice else "0",
                    "created": _now(),
                    "hstv_hil_version": __version__,
                }
                db.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())
                db.executemany(
                    "INSERT INTO laws VALUES (?, ?)",
                    [
                        (string.ascii_uppercase[i], json.dumps(dataclasses.asdict(law)))
                        for i, law in enumerate(shuffled)
                    ]
                    + (
                        [(PRACTICE, json.dumps(dataclasses.asdict(config.law)))] if practice else []
                    ),
                )
            return cls(path, db)
        except BaseException:  # no half-made file left to trip the next attempt
            db.close()
            path.unlink(missing_ok=True)
            raise

    def course(self) -> Course:
        """The course as it was when the campaign began (its own copy: editing the course
        file later changes nothing here)."""
        return course_from_text(self._course_text, f"{self.path}: course {self.settings.course}")

    def controller(self) -> tuple[ControllerConfig, Calibration]:
        """The controller and its calibration as they were when the campaign began."""
        c = self._configs
        return (
            build(ControllerConfig, c["controller_json"], f"{self.path}: controller"),
            build(Calibration, c["calibration_json"], f"{self.path}: calibration"),
        )

    def vehicle(self) -> VehicleParams:
        """The simulated vehicle as it was when the campaign began."""
        return build(VehicleParams, self._configs["vehicle_json"], f"{self.path}: vehicle")

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> Campaign:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- drivers and their stints ----
    def add_driver(self, name: str, automatic: bool = False) -> str:
        """The driver as stored: a name matching one already here (case and spaces aside) is
        that driver; a new one is added, and takes the next row of the design."""
        name = " ".join(name.split())
        if not name:
            raise ConfigError("driver name: must not be empty")
        known = self._known(name)
        if known is not None:
            stored, was_automatic = known
            if was_automatic != automatic:
                kind = "the automatic driver" if was_automatic else "a person"
                raise ConfigError(f"driver {name!r}: that name is {kind}'s here; choose another")
            return stored
        with _transaction(self._db):
            self._db.execute("INSERT INTO drivers VALUES (?, ?, ?)", (name, int(automatic), _now()))
        return name

    def _known(self, name: str) -> tuple[str, bool] | None:
        key = canonical_name(name)
        for stored, automatic in self._db.execute("SELECT name, automatic FROM drivers"):
            if canonical_name(stored) == key:
                return str(stored), bool(automatic)
        return None

    def drivers(self) -> list[str]:
        """In the order they arrived."""
        return [r[0] for r in self._db.execute("SELECT name FROM drivers ORDER BY rowid")]

    def is_automatic(self, driver: str) -> bool:
        known = self._known(driver)
        return known is not None and known[1]

    def lock_driver(self, driver: str) -> None:
        """This process drives for ``driver`` (a window at start): refused while a live
        process on this host holds the driver (its pid and since when said); a lock left by
        a process that died is taken over."""
        me, host = os.getpid(), socket.gethostname()
        with _transaction(self._db):
            row = self._db.execute(
                "SELECT pid, host, since FROM locks WHERE driver = ?", (driver,)
            ).fetchone()
            if row is not None and row[0] != me and (row[1] != host or _alive(row[0])):
                where = f"process {row[0]}" + ("" if row[1] == host else f" on {row[1]}")
                raise ConfigError(
                    f"{driver} is already driving this campaign in another window ({where}, "
                    f"since {row[2]}): close that window first"
                )
            self._db.execute(
                "INSERT OR REPLACE INTO locks VALUES (?, ?, ?, ?)", (driver, me, host, _now())
            )

    def unlock_driver(self, driver: str) -> None:
        with _transaction(self._db):
            self._db.execute(
                "DELETE FROM locks WHERE driver = ? AND pid = ?", (driver, os.getpid())
            )

    def balance(self) -> str | None:
        """None when the people fill the design's rows evenly, else the warning to show
        (the report and ``race status``): with R rows, every law is in every position equally
        often only for a multiple of R people."""
        if not self.williams_orders:
            return "orders shuffled per name (a campaign made before the design): not balanced"
        people = sum(not self.is_automatic(d) for d in self.drivers())
        rows = len(williams_rows(len(self.laws)))
        if people % rows == 0:
            return None
        nearest = (people // rows + 1) * rows
        return (
            f"{people} people on a design of {rows} rows: not balanced (every law in every "
            f"position equally often needs a multiple of {rows} people; {nearest} would be)"
        )

    def order(self, driver: str) -> list[str]:
        """The driver's order of the letters: its row of the Williams design (rows in the
        order people, and apart from them automatic drivers, arrived)."""
        letters = sorted(self.laws)
        if not self.williams_orders:
            random.Random(f"{self.settings.seed}:{driver}").shuffle(letters)
            return letters
        known = self._known(driver)
        if known is None:
            raise ConfigError(f"driver {driver!r}: not in this campaign (add_driver first)")
        stored, automatic = known
        rows_in_arrival = self._db.execute("SELECT name, automatic FROM drivers ORDER BY rowid")
        same_kind = [name for name, auto in rows_in_arrival if bool(auto) == automatic]
        rows = williams_rows(len(letters))
        return [letters[i] for i in rows[same_kind.index(stored) % len(rows)]]

    def stints(self, driver: str | None = None, practice: bool = False) -> list[Stint]:
        """The rated stints (and with ``practice`` the practice stints too)."""
        sql = "SELECT id, driver, position, letter FROM stints"
        rows = self._db.execute(
            sql
            + (" WHERE driver = ? ORDER BY position" if driver else " ORDER BY driver, position"),
            (driver,) if driver else (),
        ).fetchall()
        return [
            Stint(i, d, p, letter, self._laps(i), self._rating(i))
            for i, d, p, letter in rows
            if practice or letter != PRACTICE
        ]

    def stint_law(self, letter: str) -> SteeringLaw:
        """The law a stint drives: a compared one, or the practice law."""
        if letter == PRACTICE and self.practice_law is not None:
            return self.practice_law
        return self.laws[letter]

    def next_stint(self, driver: str) -> tuple[str, int] | None:
        """(letter, the next lap's number) of the driver's next unfinished stint, or None when
        all are done. A stint is done with all its laps (a confirmed restart is not one) and,
        for a human, a rating."""
        done = {s.letter: s for s in self.stints(driver, practice=True)}
        practice = self.settings.practice and not self.is_automatic(driver)
        if practice:
            stint = done.get(PRACTICE)
            if stint is None or len(stint.laps) < self.settings.laps:
                return PRACTICE, len(stint.laps) + 1 if stint else 1
        for letter in self.order(driver):
            stint = done.get(letter)
            if stint is None:
                return letter, 1
            if sum(not lap.restarted for lap in stint.laps) < self.settings.laps:
                return letter, len(stint.laps) + 1  # a restart does not count as a lap
            if stint.rating is None and not self.is_automatic(driver):
                return letter, len(stint.laps) + 1  # laps done, rating missing
        return None

    def stint_id(self, driver: str, letter: str) -> int:
        """The stint of this driver and law, begun now if it is new."""
        with _transaction(self._db):
            row = self._db.execute(
                "SELECT id FROM stints WHERE driver = ? AND letter = ?", (driver, letter)
            ).fetchone()
            if row:
                return int(row[0])
            position = 0 if letter == PRACTICE else self.order(driver).index(letter) + 1
            cur = self._db.execute(
                "INSERT INTO stints (driver, position, letter, started) VALUES (?, ?, ?, ?)",
                (driver, position, letter, _now()),
            )
            return int(cur.lastrowid or 0)

    # ---- the automatic driver: its parameters and its limit speeds ----
    def _meta(self, key: str) -> object | None:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else None

    def _set_meta(self, key: str, value: object) -> None:
        with _transaction(self._db):
            self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))

    def keep_auto_driver(self, name: str, parameters: dict[str, object]) -> None:
        """The automatic driver's parameters, stored with its first lap; another set of
        parameters under the same name is refused (its laps would not be comparable)."""
        stored = self._meta(f"auto_driver:{name}")
        if stored is None:
            self._set_meta(f"auto_driver:{name}", parameters)
            return
        assert isinstance(stored, dict)
        diffs = [
            f"{k} {stored.get(k)} here, {v} now"
            for k, v in parameters.items()
            if stored.get(k) != v
        ]
        if diffs:
            raise ConfigError(
                f"{self.path}: the automatic driver {name!r} drove this campaign with other "
                f"parameters ({'; '.join(diffs)}): use the same driver config, or a new campaign"
            )

    def auto_driver(self, name: str) -> dict[str, object] | None:
        stored = self._meta(f"auto_driver:{name}")
        return stored if isinstance(stored, dict) else None

    def keep_limits(self, driver: str, by_letter: dict[str, dict[str, object]]) -> None:
        """``race limit --campaign``: each law's limit speed (LawLimit.to_json), by letter."""
        self._set_meta(f"limits:{driver}", by_letter)

    def limits(self, driver: str) -> dict[str, dict[str, Any]]:
        stored = self._meta(f"limits:{driver}")
        return stored if isinstance(stored, dict) else {}

    def record_lap(self, stint: int, lap: LapResult) -> None:
        m = lap.measures
        with _transaction(self._db):
            self._db.execute(
                "INSERT INTO laps VALUES (" + ", ".join("?" * 20) + ")",
                (
                    stint,
                    lap.lap,
                    int(lap.finished),
                    lap.lap_time_s,
                    lap.penalty_s,
                    lap.total_s,
                    lap.cones_hit,
                    lap.gates_missed,
                    json.dumps(lap.missed),
                    lap.off_course_s,
                    json.dumps(lap.splits_s),
                    *(getattr(m, name) for name in MEASURES),
                    json.dumps([lap.path_x_m, lap.path_y_m]),
                    _now(),
                    int(lap.restarted),
                ),
            )

    def rate(self, stint: int, rating: Rating) -> None:
        with _transaction(self._db):
            self._db.execute(
                "INSERT OR REPLACE INTO ratings VALUES (?, ?, ?, ?, ?, ?)",
                (
                    stint,
                    rating.controllability,
                    rating.predictability,
                    rating.effort,
                    rating.comment,
                    _now(),
                ),
            )

    def _laps(self, stint: int) -> tuple[LapResult, ...]:
        rows = self._db.execute(
            "SELECT lap, finished, lap_time_s, splits_s, cones_hit, gates_missed, missed, "
            "off_course_s, penalty_s, " + ", ".join(MEASURES) + ", path, restarted "
            "FROM laps WHERE stint = ? ORDER BY lap",
            (stint,),
        ).fetchall()
        out = []
        for r in rows:
            path_x, path_y = json.loads(r[-2])
            out.append(
                LapResult(
                    lap=r[0],
                    finished=bool(r[1]),
                    lap_time_s=r[2],
                    splits_s=tuple(json.loads(r[3])),
                    cones_hit=r[4],
                    gates_missed=r[5],
                    missed=tuple(json.loads(r[6])),
                    off_course_s=r[7],
                    penalty_s=r[8],
                    measures=HandlingMeasures(*r[9 : 9 + len(MEASURES)]),
                    path_x_m=tuple(path_x),
                    path_y_m=tuple(path_y),
                    restarted=bool(r[-1]),
                )
            )
        return tuple(out)

    def _rating(self, stint: int) -> Rating | None:
        row = self._db.execute(
            "SELECT controllability, predictability, effort, comment FROM ratings WHERE stint = ?",
            (stint,),
        ).fetchone()
        return Rating(*row) if row else None


def parse_laws(text: str, base: SteeringLaw) -> list[SteeringLaw]:
    """``linear,progressive:centre_to_lock_ratio=3,hard-link`` -> laws: each the controller's
    law (``base``, with its k_max, dead zone ...) renamed, with the parameters given."""
    laws = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, *params = item.split(":")
        table = dataclasses.asdict(base) | {"name": name}
        for param in params:
            key, sep, value = param.partition("=")
            if not sep:
                raise ConfigError(f"--laws {item!r}: parameters are key=value, got {param!r}")
            try:
                table[key] = float(value)
            except ValueError:
                raise ConfigError(f"--laws {item!r}: {key} = {value!r} is not a number") from None
        laws.append(build(SteeringLaw, table, f"--laws {item}"))
    if not laws:
        raise ConfigError("--laws: give at least one law, e.g. linear,progressive,hard-link")
    return laws


def law_label(law: SteeringLaw, base: SteeringLaw) -> str:
    """The law's name, with the parameters that differ from the controller's own law."""
    changed = [
        f"{f.name}={getattr(law, f.name):g}"
        for f in dataclasses.fields(law)
        if f.name != "name" and getattr(law, f.name) != getattr(base, f.name)
    ]
    return ":".join([law.name, *changed])


def open_or_create(
    path: Path,
    *,
    course: str | None,
    laws: str | None,
    laps: int | None,
    controller: str | None,
    vehicle: str = "hstv-18t",
    seed: int | None = None,
    calibration: str | None = None,
    practice: bool = False,
) -> Campaign:
    """An existing campaign (whose settings the arguments given must match: None = not
    given), or a new one (which needs the course and the laws)."""
    if path.exists():
        campaign = Campaign.open(path)
        s = campaign.settings
        base = campaign.controller()[0].law
        for flag, value, stored in (
            ("--course", course, s.course),
            ("--laps", laps, s.laps),
            ("--controller-config", controller, s.controller),
        ):
            if value is not None and value != stored:
                campaign.close()
                raise ConfigError(f"{path}: the campaign has {flag} {stored}, not {value}")
        if laws is not None and set(parse_laws(laws, base)) != set(campaign.laws.values()):
            campaign.close()
            raise ConfigError(f"{path}: the campaign compares other laws than --laws {laws}")
        if practice and not s.practice:
            campaign.close()
            raise ConfigError(
                f"{path}: the campaign has no practice stint (--practice is chosen when a "
                "campaign is made: its drivers must all drive the same stints)"
            )
        return campaign
    if course is None or laws is None:
        raise ConfigError(f"{path}: a new campaign needs --course and --laws")
    controller = controller or "paper"
    base = load_controller_config(controller).law
    return Campaign.create(
        path,
        course=course,
        laws=parse_laws(laws, base),
        laps=laps or 2,
        controller=controller,
        vehicle=vehicle,
        seed=seed,
        calibration=calibration,
        practice=practice,
    )


def check_laws(laws: Sequence[SteeringLaw]) -> None:
    if not 1 <= len(laws) <= 26:
        raise ConfigError(f"laws: {len(laws)} given; a campaign compares 1 to 26")
    if len(set(laws)) != len(laws):
        raise ConfigError("laws: the same law (with the same parameters) is given twice")


@contextlib.contextmanager
def _transaction(db: sqlite3.Connection) -> Iterator[None]:
    """BEGIN IMMEDIATE ... COMMIT, or ROLLBACK on an exception."""
    db.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        db.execute("ROLLBACK")
        raise
    db.execute("COMMIT")
