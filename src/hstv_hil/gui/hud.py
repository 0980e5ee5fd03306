"""The heads-up display over the view: lap, lap time, deltas to the best and the last lap,
split deltas, every penalty as it happens and the lap's totals, a track-limits warning while
the hull is outside the lane, the start countdown, and a minimap of the course.

``HudState`` is what is shown (set by the race director, no Qt); ``Hud`` paints it over
whichever view is in front, without taking the mouse.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from hstv_hil.gui.driver_view import qpath
from hstv_hil.gui.text import lap_clock, signed
from hstv_hil.scenarios.course import Course

NOTICE_S = 4.0  # a penalty stays in the HUD this long (simulated time)
MINIMAP_PX = 170
BOX_W, PENALTY_W = 250, 210  # the lap box's and the penalty box's widths
DRIVE_W, DRIVE_H = 220, 88  # the drive box (speed, gear, rpm)
_GOOD, _BAD, _INK = QtGui.QColor("#27ae60"), QtGui.QColor("#e74c3c"), QtGui.QColor("white")
_PENALTY, _PROGRESS = QtGui.QColor(192, 57, 43, 215), QtGui.QColor(39, 120, 70, 215)
_FLASH = QtGui.QColor(211, 84, 0, 235)  # a refused gear change and the like


@dataclass(frozen=True)
class Notice:
    t_s: float  # simulated time it happened
    kind: str  # cone, gate-missed, off-course, dnf (in red); split, lap (in green)
    text: str


@dataclass
class HudState:
    lap: str = ""
    lap_time_s: float | None = None  # None: no lap running
    delta_best_s: float | None = None  # the running lap against the best / last lap here
    delta_last_s: float | None = None
    splits: list[str] = field(default_factory=list)
    cones: int = 0
    gates_missed: int = 0
    off_course_s: float = 0.0
    penalty_s: float = 0.0
    off_course_now: bool = False
    countdown: str | None = None
    notices: list[Notice] = field(default_factory=list)
    t_s: float = 0.0
    speed_kmh: float | None = None  # the drive box: None before any telemetry
    gear: str = ""
    engine_rpm: float = 0.0
    rpm_full: float = 1.0  # the rpm bar's full scale (rated speed)
    shift: str = ""  # "UP" / "DOWN": the shift cue, "" none

    def drive(self) -> list[str]:
        """The drive box's lines: speed, gear and engine speed, the shift cue."""
        if self.speed_kmh is None:
            return []
        cue = [f"shift {self.shift.lower()}"] if self.shift else []
        speed, gear, rpm = (
            f"{self.speed_kmh:.0f} km/h",
            f"gear {self.gear}",
            f"{self.engine_rpm:.0f} rpm",
        )
        return [speed, gear, rpm, *cue]

    def recent(self) -> list[Notice]:
        return [n for n in self.notices if 0.0 <= self.t_s - n.t_s < NOTICE_S][-5:]

    def deltas(self) -> list[tuple[str, bool]]:
        """The running lap against the best and the last: (text, ahead or level)."""
        return [
            (f"{signed(delta)} to {name}", round(delta, 2) <= 0)
            for name, delta in (("best", self.delta_best_s), ("last", self.delta_last_s))
            if delta is not None
        ]

    def penalty_rows(self) -> list[tuple[str, bool]]:
        """This lap's penalties by kind and in all: (text, any incurred)."""
        if self.lap_time_s is None:
            return []
        return [
            (f"cones {self.cones}", self.cones > 0),
            (f"gates missed {self.gates_missed}", self.gates_missed > 0),
            (f"off course {self.off_course_s:.1f} s", self.off_course_s > 0),
            (f"penalty +{self.penalty_s:.1f} s", self.penalty_s > 0),
        ]

    def texts(self) -> list[str]:
        """Every line the HUD paints, in order (what a test reads)."""
        out = [self.lap] if self.lap else []
        if self.lap_time_s is not None:
            out.append(lap_clock(self.lap_time_s))
        out += [text for text, _ in self.deltas()] + self.splits[-3:]
        out += [text for text, _ in self.penalty_rows()] + [n.text for n in self.recent()]
        if self.off_course_now:
            out.append("TRACK LIMITS")
        if self.countdown:
            out.append(self.countdown)
        return out + self.drive()


class Hud(QtWidgets.QWidget):
    def __init__(self, parent: QtWidgets.QWidget) -> None:
        super().__init__(parent)
        self.setAttribute(QtCore.Qt.WidgetAttribute.WA_TransparentForMouseEvents)
        self.setAttribute(QtCore.Qt.WidgetAttribute.WA_NoSystemBackground)
        self.state = HudState()
        self.flash = ""  # the window's message of the moment (a refused gear change)
        self.alert = ""  # a standing one: the loop is gone (the window's _watch_loop)
        self.minimap = True
        self._map_path: QtGui.QPainterPath | None = None
        self._map_fit: tuple[float, float, float] = (0.0, 0.0, 1.0)  # x0, y0, px per m
        self.pose = (0.0, 0.0, 0.0)
        self.boxes: dict[str, QtCore.QRectF] = {}  # what the last paint drew where (tests)

    def show_course(self, course: Course) -> None:
        xy = course.xy
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        scale = (MINIMAP_PX - 16) / max(float((hi - lo).max()), 1.0)
        self._map_fit = (float(lo[0]), float(lo[1]), scale)
        px = self._to_map(xy)
        self._map_path = qpath(px)
        self.update()

    def _to_map(self, xy: np.ndarray) -> np.ndarray:
        x0, y0, scale = self._map_fit
        return np.column_stack(
            [8 + (xy[:, 0] - x0) * scale, MINIMAP_PX - 8 - (xy[:, 1] - y0) * scale]
        )

    def set_state(self, state: HudState) -> None:
        self.state = state
        self.update()

    def paintEvent(self, event: QtGui.QPaintEvent) -> None:
        """The corners: lap (top left), minimap and the lap's penalties (top right), the
        drive box (bottom right), notices under the lap box; a banner in the free middle
        (below the top right column, above the drive box), never over another box."""
        p = QtGui.QPainter(self)
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        s = self.state
        self.boxes = {}
        below = self._timing(p, s)
        if self.minimap and self._map_path is not None:
            self._paint_minimap(p)
        self._penalties(p, s, below)
        self._drive(p, s)
        if s.off_course_now:
            self._banner(p, "TRACK LIMITS", _BAD, 20)
        if self.alert:
            self._banner(p, self.alert, _BAD, 22)
        elif s.countdown:
            self._banner(p, s.countdown, QtGui.QColor(20, 20, 20, 170), 64)
        p.end()

    def _box(self, p: QtGui.QPainter, rect: QtCore.QRectF, name: str = "") -> None:
        p.setPen(QtCore.Qt.PenStyle.NoPen)
        p.setBrush(QtGui.QColor(20, 24, 28, 165))
        p.drawRoundedRect(rect, 6, 6)
        if name:
            self.boxes[name] = rect

    def _drive(self, p: QtGui.QPainter, s: HudState) -> None:
        """Speed (large), gear and engine speed with its bar at the bottom right; the bar
        and the cue turn red for a shift up, amber for a shift down."""
        lines = s.drive()
        if not lines:
            return
        rect = QtCore.QRectF(self.width() - DRIVE_W - 10, self.height() - DRIVE_H - 10, DRIVE_W,
                             DRIVE_H)  # fmt: skip
        self._box(p, rect, "drive")
        x, y = rect.left() + 12, rect.top()
        self._text(p, x, y + 36, lines[0], 30)
        self._text(p, x, y + 60, f"{lines[1]}   {lines[2]}", 15)
        cue = {"UP": _BAD, "DOWN": _FLASH}.get(s.shift, _GOOD)
        fill = min(max(s.engine_rpm / s.rpm_full, 0.0), 1.0) if s.rpm_full > 0 else 0.0
        bar = QtCore.QRectF(x, y + 70, DRIVE_W - 24, 8)
        p.setBrush(QtGui.QColor(255, 255, 255, 50))
        p.drawRect(bar)
        p.setBrush(cue)
        p.drawRect(QtCore.QRectF(bar.left(), bar.top(), bar.width() * fill, bar.height()))
        if s.shift:
            self._text(p, rect.right() - 92, y + 36, lines[3].upper(), 14, cue)

    def _text(
        self,
        p: QtGui.QPainter,
        x: float,
        y: float,
        text: str,
        size: int,
        colour: QtGui.QColor = _INK,
    ) -> None:
        font = p.font()
        font.setPixelSize(size)
        font.setBold(True)
        p.setFont(font)
        p.setPen(colour)
        p.drawText(QtCore.QPointF(x, y), text)

    def _timing(self, p: QtGui.QPainter, s: HudState) -> float:
        """The lap box at the top left; where it ends."""
        if not s.lap and s.lap_time_s is None:
            return 0.0
        deltas, splits = s.deltas(), s.splits[-3:]
        height = 66 + 24 * len(deltas) + 22 * len(splits)
        self._box(p, QtCore.QRectF(10, 10, BOX_W, height), "lap")
        self._text(p, 22, 34, s.lap, 15)
        y = 64.0
        self._text(p, 22, y, lap_clock(s.lap_time_s) if s.lap_time_s is not None else "-", 28)
        for text, ahead in deltas:
            y += 24
            self._text(p, 22, y, text, 16, _GOOD if ahead else _BAD)
        for line in splits:
            y += 22
            self._text(p, 22, y, line, 13)
        return 10.0 + height

    def _penalties(self, p: QtGui.QPainter, s: HudState, below_y: float) -> None:
        """This lap's totals at the top right, left of the minimap (under it where the view
        is too narrow for the three side by side); the fresh notices under the lap box."""
        rows = s.penalty_rows()
        mini = self.minimap and self._map_path is not None
        right, top = self.width() - (MINIMAP_PX + 20 if mini else 10), 10.0
        if right - PENALTY_W < BOX_W + 20:
            right, top = self.width() - 10, (MINIMAP_PX + 20 if mini else 10)
        if rows:
            box = QtCore.QRectF(right - PENALTY_W, top, PENALTY_W, 12 + 24 * len(rows))
            self._box(p, box, "penalties")
        for i, (text, incurred) in enumerate(rows):
            self._text(
                p, right - PENALTY_W + 12, top + 22 + 24 * i, text, 14, _BAD if incurred else _INK
            )
        y = below_y + 30
        lines = [(self.flash, _FLASH)] if self.flash else []  # the window's message first
        for notice in reversed(s.recent()):  # then the newest first
            penalty = notice.kind in ("cone", "gate-missed", "off-course", "dnf")
            lines.append((notice.text, _PENALTY if penalty else _PROGRESS))
        for i, (text, colour) in enumerate(lines):
            width = 14 + 9 * len(text)
            rect = QtCore.QRectF(10, y - 20, width, 28)
            for name in ("penalties", "minimap"):  # a long line passes under those
                other = self.boxes.get(name)
                if other is not None and rect.intersects(other):
                    y = other.bottom() + 30
                    rect = QtCore.QRectF(10, y - 20, width, 28)
            p.setPen(QtCore.Qt.PenStyle.NoPen)
            p.setBrush(colour)
            p.drawRoundedRect(rect, 5, 5)
            self.boxes[f"notice {i}"] = rect
            self._text(p, 18, y, text, 15)
            y += 34

    def _banner(self, p: QtGui.QPainter, text: str, colour: QtGui.QColor, size: int) -> None:
        """Centred in the band free of the other boxes (smaller where the band is narrow)."""
        top = max((r.bottom() for r in self.boxes.values() if r.top() < self.height() / 2),
                  default=0.0) + 10  # fmt: skip
        drive = self.boxes.get("drive")
        bottom = (drive.top() if drive is not None else self.height()) - 10
        size = max(14, min(size, int((bottom - top) / 1.6)))
        font = p.font()
        font.setPixelSize(size)
        font.setBold(True)
        width = QtGui.QFontMetrics(font).horizontalAdvance(text) + 40
        y = max(top, min(self.height() / 2 - 0.8 * size, bottom - 1.6 * size))
        rect = QtCore.QRectF((self.width() - width) / 2, y, width, size * 1.6)
        self.boxes[f"banner {text}"] = rect
        p.setPen(QtCore.Qt.PenStyle.NoPen)
        p.setBrush(colour)
        p.drawRoundedRect(rect, 8, 8)
        p.setFont(font)
        p.setPen(_INK)
        p.drawText(rect, QtCore.Qt.AlignmentFlag.AlignCenter, text)

    def _paint_minimap(self, p: QtGui.QPainter) -> None:
        assert self._map_path is not None
        p.save()
        p.translate(self.width() - MINIMAP_PX - 10, 10)
        self._box(p, QtCore.QRectF(0, 0, MINIMAP_PX, MINIMAP_PX))
        self.boxes["minimap"] = QtCore.QRectF(self.width() - MINIMAP_PX - 10, 10, MINIMAP_PX,
                                              MINIMAP_PX)  # fmt: skip
        p.setBrush(QtCore.Qt.BrushStyle.NoBrush)
        p.setPen(QtGui.QPen(QtGui.QColor("#d9d2c0"), 4))
        p.drawPath(self._map_path)
        x, y, heading = self.pose
        ((mx, my),) = self._to_map(np.array([[x, y]]))
        p.setPen(QtGui.QPen(QtGui.QColor("#e74c3c"), 2))
        p.setBrush(QtGui.QColor("#e74c3c"))
        p.drawEllipse(QtCore.QPointF(mx, my), 4.5, 4.5)
        p.drawLine(
            QtCore.QPointF(mx, my),
            QtCore.QPointF(mx + 11 * np.cos(heading), my - 11 * np.sin(heading)),
        )
        p.restore()


class Stage(QtWidgets.QWidget):
    """The views one above the other (one in front), the HUD over whichever it is."""

    def __init__(self, *views: QtWidgets.QWidget) -> None:
        super().__init__()
        self.layers = QtWidgets.QStackedLayout(self)
        for view in views:
            self.layers.addWidget(view)
        self.hud = Hud(self)

    def show_view(self, view: QtWidgets.QWidget) -> None:
        self.layers.setCurrentWidget(view)
        self.hud.raise_()

    def resizeEvent(self, event: QtGui.QResizeEvent) -> None:
        super().resizeEvent(event)
        self.hud.setGeometry(self.rect())
        self.hud.raise_()
