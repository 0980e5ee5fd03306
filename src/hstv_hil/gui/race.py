"""Racing in the window: the course in the view, live lap timing, and a campaign's stints.

``RaceDirector`` feeds the telemetry the window pulls (60 Hz) to a ``LapTimer``. With a
campaign it runs the driver's stints in the driver's own order: it sets the law (shown only
as its letter), puts the vehicle at the start, records every lap in the campaign file as the
lap ends, and after the stint's last lap pauses and asks for the rating. An open course
(slalom, lane change) puts the vehicle back at its start after each lap; a circuit runs its
laps one after another. A reset (Backspace) in the middle of a lap records it as a DNF.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sqlite3
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from PySide6 import QtCore, QtWidgets

from hstv_hil.gui.hud import HudState, Notice
from hstv_hil.gui.instruments import GEARS
from hstv_hil.gui.text import lap_clock, signed
from hstv_hil.model.params import RPM
from hstv_hil.race.campaign import PRACTICE, Campaign, Rating
from hstv_hil.race.deltas import LapDeltas
from hstv_hil.race.runner import course_start
from hstv_hil.race.timing import Footprint, LapResult, LapTimer, TimingEvent
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.course import Course

if TYPE_CHECKING:
    from hstv_hil.gui.window import MainWindow

#: (key, question, anchor at 1, anchor at 10)
CRITERIA_TEXT = (
    ("controllability", "Controllability", "1 = out of control", "10 = always under control"),
    ("predictability", "Predictability", "1 = never as I expected", "10 = always as expected"),
    ("effort", "Effort", "1 = exhausting", "10 = effortless"),
)
_C = COLUMN
SHIFT_UP_FRACTION = 0.95  # of rated engine speed: the cue to shift up


@dataclass(frozen=True)
class RaceSetup:
    """What ``hstv-hil gui --course C [--campaign F --driver NAME]`` races."""

    course: Course
    campaign: Campaign | None = None
    driver: str | None = None


class Scale(QtWidgets.QWidget):
    """One criterion: ten buttons 1 .. 10 between the scale's two anchors, none chosen."""

    changed = QtCore.Signal()

    def __init__(self, low: str, high: str) -> None:
        super().__init__()
        grid = QtWidgets.QGridLayout(self)
        grid.setContentsMargins(0, 0, 0, 6)
        grid.setVerticalSpacing(0)
        self.group = QtWidgets.QButtonGroup(self)
        for score in range(1, 11):
            button = QtWidgets.QRadioButton(str(score))
            self.group.addButton(button, score)
            grid.addWidget(button, 0, score - 1)
        anchor_low, anchor_high = QtWidgets.QLabel(low), QtWidgets.QLabel(high)
        for label in (anchor_low, anchor_high):
            label.setStyleSheet("color: #555; font-size: 9pt")
        grid.addWidget(anchor_low, 1, 0, 1, 5, QtCore.Qt.AlignmentFlag.AlignLeft)
        grid.addWidget(anchor_high, 1, 5, 1, 5, QtCore.Qt.AlignmentFlag.AlignRight)
        self.group.idClicked.connect(lambda _id: self.changed.emit())

    def value(self) -> int | None:
        score = self.group.checkedId()
        return score if score > 0 else None

    def set_value(self, score: int) -> None:
        self.group.button(score).setChecked(True)
        self.changed.emit()


class RatingDialog(QtWidgets.QDialog):
    """1-10 on each criterion, anchored at both ends, nothing pre-chosen (saving needs every
    score), and a comment, for the stint just driven (law by letter)."""

    def __init__(self, letter: str, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle(f"Rate law {letter}")
        self.setMinimumWidth(640)
        form = QtWidgets.QFormLayout(self)
        form.addRow(QtWidgets.QLabel(f"<b>How did law {letter} drive?</b>"))
        self.scores: dict[str, Scale] = {}
        for key, text, low, high in CRITERIA_TEXT:
            scale = Scale(low, high)
            scale.setObjectName(key)
            scale.changed.connect(self._check_complete)
            form.addRow(text, scale)
            self.scores[key] = scale
        self.comment = QtWidgets.QPlainTextEdit()
        self.comment.setPlaceholderText("what stood out (optional)")
        self.comment.setFixedHeight(90)
        form.addRow("Comment", self.comment)
        buttons = QtWidgets.QDialogButtonBox()
        self.save = buttons.addButton(
            "Save rating", QtWidgets.QDialogButtonBox.ButtonRole.AcceptRole
        )
        buttons.addButton("Later", QtWidgets.QDialogButtonBox.ButtonRole.RejectRole)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)
        self._check_complete()

    def _missing(self) -> list[str]:
        return [key for key, scale in self.scores.items() if scale.value() is None]

    def _check_complete(self) -> None:
        missing = self._missing()
        self.save.setEnabled(not missing)
        self.save.setToolTip(f"choose a score for: {', '.join(missing)}" if missing else "")

    def accept(self) -> None:
        if not self._missing():  # every score, or no save (the button is disabled until then)
            super().accept()

    def rating(self) -> Rating:
        c, p, e = (
            self.scores[key].value() for key in ("controllability", "predictability", "effort")
        )
        if c is None or p is None or e is None:
            raise ValueError(f"no score yet for: {', '.join(self._missing())}")
        return Rating(c, p, e, self.comment.toPlainText().strip())


class RacePanel(QtWidgets.QGroupBox):
    """Live timing: the stint, the lap, its time, splits, penalties, the laps so far."""

    def __init__(self, course: Course) -> None:
        super().__init__(f"race: {course.name}")
        grid = QtWidgets.QGridLayout(self)
        self.values: dict[str, QtWidgets.QLabel] = {}
        for i, (key, title) in enumerate(
            (("stint", "stint"), ("lap", "lap"), ("time", "time"), ("penalty", "penalties"))
        ):
            value = QtWidgets.QLabel("-")
            value.setObjectName(key)
            value.setStyleSheet("font-size: 14px; font-weight: bold;")
            grid.addWidget(QtWidgets.QLabel(title), i, 0)
            grid.addWidget(value, i, 1)
            self.values[key] = value
        self.laps = QtWidgets.QListWidget()
        self.laps.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        self.laps.setMaximumHeight(90)
        grid.addWidget(self.laps, 4, 0, 1, 2)


class RaceDirector(QtCore.QObject):
    def __init__(
        self,
        window: MainWindow,
        course: Course,
        campaign: Campaign | None = None,
        driver: str | None = None,
    ) -> None:
        super().__init__(window)
        self.window, self.course, self.campaign, self.driver = window, course, campaign, driver
        self.panel = RacePanel(course)
        self._footprint = Footprint.of(window.vehicle)
        self.timer = self._new_timer()
        self.letter: str | None = None
        self.stint: int | None = None
        self.lap_number = 1  # the next lap to be recorded (its number in the file)
        self.counted = 0  # this stint's laps that count (a confirmed restart does not)
        self.dialog: RatingDialog | None = None
        self.finished = False
        self._last_tick = -1.0
        self._skip_until_reset = False
        self._marked: set[int] = set()
        self._t_s = 0.0  # simulated time of the last row
        self._last_row: npt.NDArray[np.float64] | None = None  # for the drive box
        self.deltas = LapDeltas()  # against this stint's best and last lap
        self._notices: list[Notice] = []
        self._splits: list[str] = []  # this lap's, as the HUD shows them
        self.countdown: str | None = None  # set by the window while it counts down
        self.awaiting_start = False  # a campaign's next stint is set up, paused: F5 starts it
        self.restart_next = False  # the next reset is a restart the driver confirmed
        window.show_course(course)

    def release(self) -> None:
        """The window closes: its driver may drive in another one."""
        if self.campaign is not None and self.driver is not None:
            # a campaign closed before its window holds nothing to release: the lock names
            # this process, and a dead process's lock is taken over
            with contextlib.suppress(sqlite3.ProgrammingError):
                self.campaign.unlock_driver(self.driver)

    def _new_timer(self) -> LapTimer:
        return LapTimer(self.course, self._footprint)

    # ---- stints ----
    def begin(self) -> None:
        """Free practice without a campaign; else the driver's next stint."""
        if self.campaign is None:
            self._show("stint", "practice (no campaign)")
            self._to_start()
            return
        if self.driver is None:
            raise ValueError("a campaign needs the driver's name")
        self.driver = self.campaign.add_driver(self.driver)  # "anna " is "Anna"
        self.campaign.lock_driver(self.driver)  # a second window for them is refused
        todo = self.campaign.next_stint(self.driver)
        if todo is None:
            self._done()
            return
        self.letter, self.lap_number = todo
        self.stint = self.campaign.stint_id(self.driver, self.letter)
        if self.letter == PRACTICE:
            self._show("stint", "practice (not rated)")
        else:
            position = self.campaign.order(self.driver).index(self.letter) + 1
            self._show("stint", f"law {self.letter} ({position} of {len(self.campaign.laws)})")
        self.window.setWindowTitle(f"hstv-hil - {self.driver} - law {self.letter}")
        self.window.set_law(self.campaign.stint_law(self.letter))
        self.panel.laps.clear()
        self.deltas = LapDeltas()
        self._notices, self._splits = [], []  # a new stint: nothing of the last one shows
        stints = self.campaign.stints(self.driver, practice=True)
        laps = next(s for s in stints if s.id == self.stint).laps
        for lap in laps:
            self._list(lap)
            self.deltas.lap_done(lap, driven_here=False)
        self.counted = sum(not lap.restarted for lap in laps)
        if self.counted >= self.campaign.settings.laps:  # laps driven, rating missing
            self._ask_rating()
            return
        self._to_start()
        self.window.statusBar().showMessage(
            f"{self.driver}: law {self.letter}, lap {self.counted + 1} of "
            f"{self.campaign.settings.laps}: F5 / Start, then drive",
            10000,
        )

    def _to_start(self) -> None:
        """The vehicle at the course's start at its speed (at rest with ``standing_start``
        outside a campaign), accelerator half down."""
        start = course_start(self.course)
        if self.window.standing_start and self.campaign is None:  # a campaign's laps compare
            start = dataclasses.replace(start, speed_m_s=0.0)  # only from the course's start
        self.window.session.reset(start)
        self.window.forget_trail()
        self.window.show_still(start)
        self.window.set_gear(self.course.config.gear)
        self.window.accel.setValue(50)
        self.window.wheel.set_angle(0.0)
        self.window.release_keys()
        self.timer = self._new_timer()
        # rows still on their way from before the reset are not this lap's; with no row
        # seen yet there is nothing to skip (the first row will not look like a reset)
        self._skip_until_reset = self._last_tick >= 0

    def _ask_rating(self) -> None:
        if self.window.session.running and not self.window.session.paused:
            self.window.session.pause()
        assert self.letter is not None
        self.dialog = RatingDialog(self.letter, self.window)
        self.dialog.accepted.connect(self._rated)
        self.dialog.rejected.connect(self._rating_later)
        self.dialog.open()

    def _rated(self) -> None:
        """Stored; the next stint is set up and waits, paused, for F5 and its countdown
        (never rolling on by itself)."""
        assert self.campaign is not None and self.stint is not None and self.dialog is not None
        self.campaign.rate(self.stint, self.dialog.rating())
        self.dialog = None
        self.awaiting_start = True
        self.begin()

    def _rating_later(self) -> None:
        """No more timing in this window (the stint's laps are done): reopening the campaign
        asks for the rating again and goes on."""
        self.dialog = None
        self.finished = True
        self._show("stint", f"law {self.letter}: not rated")
        self.window.statusBar().showMessage(
            "not rated: reopen the campaign to rate this law and go on", 10000
        )

    def _done(self) -> None:
        """Every stint driven: the loop stops (a paused flag read back from the loop's
        process may be stale, so pausing is not enough)."""
        self.finished = True
        self.awaiting_start = False
        self._show("stint", "all laws driven - thank you")
        self.window.statusBar().showMessage(f"{self.driver}: every stint done", 10000)
        self.window.session.stop()

    # ---- telemetry ----
    def feed(self, rows: npt.NDArray[np.float64]) -> None:
        for row in rows:
            tick = row[_C["tick"]]
            if tick < self._last_tick:  # the session was reset
                self._reset_seen(row[_C["t_s"]])
            self._last_tick = tick
            if self._skip_until_reset or self.dialog is not None or self.finished:
                continue
            for event in self.timer.feed(
                float(row[_C["t_s"]]),
                float(row[_C["x_m"]]),
                float(row[_C["y_m"]]),
                float(row[_C["heading_rad"]]),
                float(row[_C["steering_angle_deg"]]),
                float(row[_C["ay_m_s2"]]),
                float(row[_C["vx_m_s"]]),
            ):
                self._event(event)
                if self.dialog is not None or self._skip_until_reset:
                    break
            if self.timer.lap_running:
                t_s = float(row[_C["t_s"]])
                self.deltas.sample(self.timer.lap_distance_m, self.timer.lap_time(t_s))
        if rows.shape[0]:
            self._t_s = float(rows[-1][_C["t_s"]])
            self._last_row = rows[-1].copy()
        self._show_live()

    def _reset_seen(self, t_s: float) -> None:
        # simulated time starts again: the notices keep their age on the new time base (else
        # the old ones would come back, "in the future", once time passes theirs again)
        self._notices = [dataclasses.replace(n, t_s=n.t_s - self._t_s + t_s) for n in self._notices]
        if self._skip_until_reset:  # the reset we asked for
            self._skip_until_reset = False
            return
        if self.timer.lap_running:  # restarted in the middle of a lap: a DNF, or a restart
            lap = dataclasses.replace(self.timer.abandon(t_s), restarted=self.restart_next)
            self._lap_done(lap)
        self.restart_next = False
        self.timer = self._new_timer()

    def _event(self, event: TimingEvent) -> None:
        self._notify(event)
        if event.kind in ("lap", "dnf") and event.lap is not None:
            self._lap_done(event.lap)
            again = self.dialog is None and not self.finished and not self.window.scripted
            if again and not self.course.closed:
                self._to_start()  # an open course: back to the start for the next lap
        elif event.kind in ("split", "gate-missed", "cone", "off-course"):
            self.window.statusBar().showMessage(event.text, 3000)

    def _notify(self, event: TimingEvent) -> None:
        """The HUD's line for the event: every penalty with what it costs, splits and the
        lap with their deltas to this stint's best."""
        pen, d = self.course.config.penalties, self.deltas
        text = {
            "cone": f"cone hit +{pen.cone_s:g} s",
            "gate-missed": f"{event.text} +{pen.gate_missed_s:g} s",
            "off-course": f"off course +{pen.off_course_s_per_s:g} s per s",
            "dnf": f"DNF ({event.text})",
        }.get(event.kind)
        if event.kind == "lap-start":
            self._splits = []
            d.start_lap()
        elif event.kind == "split":
            split_s = self.timer.lap_time(event.t_s)
            delta = d.split_delta(d.best, len(self._splits), split_s)
            text = f"{event.gate} {lap_clock(split_s)}" + (
                f"  {signed(delta)}" if delta is not None else ""
            )
            self._splits.append(text)
        elif event.kind == "lap" and event.lap is not None:
            lap, added = event.lap, event.lap.penalty_s
            # "to best" on the study's score, lap time + penalties, as the best is chosen
            best = f"  {signed(lap.total_s - d.best.total_s)} to best" if d.best else ""
            penalty = f" +{added:.1f} s" if added else ""
            text = f"lap {lap_clock(lap.lap_time_s)}{penalty}{best}"
        if text is not None:
            self._notices = [*self._notices[-20:], Notice(event.t_s, event.kind, text)]

    def _lap_done(self, lap: LapResult) -> None:
        lap = dataclasses.replace(lap, lap=self.lap_number)
        self.counted += not lap.restarted
        self._list(lap)
        self.deltas.lap_done(lap)
        self.lap_number += 1
        if self.campaign is not None and self.stint is not None:
            self.campaign.record_lap(self.stint, lap)  # committed now: nothing lost on a crash
            if self.counted >= self.campaign.settings.laps:
                if self.letter == PRACTICE:  # unrated: on to the first rated stint
                    self.begin()
                else:
                    self._ask_rating()

    def _list(self, lap: LapResult) -> None:
        dnf = "" if lap.finished else " DNF"
        self.panel.laps.addItem(
            f"lap {lap.lap}: {lap.lap_time_s:.2f} s + {lap.penalty_s:.1f} s "
            f"({lap.cones_hit} cones, {lap.gates_missed} missed){dnf}"
        )
        self.panel.laps.scrollToBottom()

    def _show(self, key: str, text: str) -> None:
        self.panel.values[key].setText(text)

    def _lap_text(self) -> str:
        """3 (no campaign), 2 of 4, all 4 laps driven."""
        total = self.campaign.settings.laps if self.campaign else None
        if total is None:
            return f"{self.lap_number}"
        if self.counted >= total:
            return f"all {total} laps driven"
        return f"{self.counted + 1} of {total}"

    def _show_live(self) -> None:
        self._show("lap", self._lap_text())
        running = self.timer.lap_running
        self._show("time", f"{self.timer.lap_time(self._t_s):.2f} s" if running else "-")
        timer, hit = self.timer, self.timer.cones_this_lap
        self._show(
            "penalty",
            f"+{timer.penalty_s_this_lap:.1f} s ({len(hit)} cones, "
            f"{len(timer.missed_this_lap)} missed, {timer.off_course_s_this_lap:.1f} s off)"
            if running
            else "-",
        )
        if hit != self._marked:
            self.window.mark_cones(hit)
            self._marked = hit
        self.window.hud.set_state(self.hud_state())

    def _drive(self, state: HudState) -> None:
        """Speed, gear, engine speed and the shift cue: up near rated speed below the top
        gear, down when the engine lugs below the clutch's full engagement above 1st."""
        row = self._last_row
        if row is None:
            return
        v = self.window.vehicle
        gear = int(row[_C["gear"]])
        rpm = float(row[_C["engine_rad_s"]]) / RPM
        rated = v.engine.rated_rpm
        top = len(v.forward_gears)
        state.speed_kmh, state.engine_rpm, state.rpm_full = (
            3.6 * float(row[_C["speed_m_s"]]),
            rpm,
            rated,
        )
        state.gear = GEARS.get(gear, str(gear))
        if 1 <= gear < top and rpm >= SHIFT_UP_FRACTION * rated:
            state.shift = "UP"
        elif gear > 1 and rpm < v.transmission.clutch_engage_full_rpm:
            state.shift = "DOWN"

    def hud_state(self) -> HudState:
        t, timer, d = self._t_s, self.timer, self.deltas
        lap = self._lap_text()
        session = self.window.session
        waiting = "F5 to start" if self.awaiting_start or not session.running else None
        paused = "PAUSED" if session.running and session.paused and self.dialog is None else None
        state = HudState(
            lap=lap if lap.startswith("all") else f"lap {lap}",
            countdown=self.countdown or (None if self.finished else waiting or paused),
            notices=self._notices,
            t_s=t,
        )
        self._drive(state)
        if not timer.lap_running:
            return state
        elapsed, distance = timer.lap_time(t), timer.lap_distance_m
        state.lap_time_s = elapsed
        state.delta_best_s = d.delta(d.best, distance, elapsed)
        state.delta_last_s = d.delta(d.last, distance, elapsed)
        state.splits = list(self._splits)
        state.cones = len(timer.cones_this_lap)
        state.gates_missed = len(timer.missed_this_lap)
        state.off_course_s = timer.off_course_s_this_lap
        state.penalty_s = timer.penalty_s_this_lap
        state.off_course_now = timer.off_course_now
        return state
