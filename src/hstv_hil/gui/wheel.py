"""The virtual steering wheel: drawn turning with the angle, dragged with the mouse.

Positive angle = turned left = counter-clockwise on the screen. The rim shows the +-alpha_max
travel (end stops) and the dead zone at the top; the centre shows the angle in degrees.
"""

from __future__ import annotations

import math

from PySide6 import QtCore, QtGui, QtWidgets


class SteeringWheel(QtWidgets.QWidget):
    angleChanged = QtCore.Signal(float)

    def __init__(
        self, alpha_max_deg: float, dead_zone_deg: float, parent: QtWidgets.QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.alpha_max_deg = alpha_max_deg
        self.dead_zone_deg = dead_zone_deg
        self.limit_deg = alpha_max_deg  # the law's lock: beyond it nothing changes
        self._angle = 0.0
        self._drag_from: float | None = None
        self.setMinimumSize(180, 180)
        self.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        self.setToolTip("Drag to steer; keyboard: Left / Right (held where let go), C centres")

    @property
    def angle_deg(self) -> float:
        return self._angle

    def display(self, angle_deg: float) -> None:
        """Show an angle set elsewhere (a scripted driver) without reporting it back."""
        if angle_deg != self._angle:
            self._angle = angle_deg
            self.update()

    def set_lock(self, alpha_max_deg: float, dead_zone_deg: float) -> None:
        """Another law's lock (a campaign's stints): the wheel stops there."""
        self.alpha_max_deg = self.limit_deg = alpha_max_deg
        self.dead_zone_deg = dead_zone_deg
        self.set_angle(self._angle)

    def set_angle(self, angle_deg: float) -> None:
        angle = max(-self.limit_deg, min(self.limit_deg, angle_deg))
        if angle != self._angle:
            self._angle = angle
            self.update()
            self.angleChanged.emit(angle)

    # ---- mouse: the wheel follows the cursor's angle about the centre ----
    def _cursor_angle(self, pos: QtCore.QPointF) -> float:
        c = QtCore.QPointF(self.width() / 2, self.height() / 2)
        return math.degrees(math.atan2(-(pos.y() - c.y()), pos.x() - c.x()))

    def mousePressEvent(self, event: QtGui.QMouseEvent) -> None:
        self._drag_from = self._cursor_angle(event.position())

    def mouseMoveEvent(self, event: QtGui.QMouseEvent) -> None:
        if self._drag_from is None:
            return
        now = self._cursor_angle(event.position())
        delta = (now - self._drag_from + 180.0) % 360.0 - 180.0
        self._drag_from = now
        self.set_angle(self._angle + delta)

    def mouseReleaseEvent(self, event: QtGui.QMouseEvent) -> None:
        self._drag_from = None

    @property
    def dragging(self) -> bool:
        return self._drag_from is not None

    # ---- drawing ----
    def paintEvent(self, event: QtGui.QPaintEvent) -> None:
        p = QtGui.QPainter(self)
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        side = min(self.width(), self.height()) - 16
        r = side / 2
        p.translate(self.width() / 2, self.height() / 2)
        # travel marks: dead zone (grey) and +-alpha_max (red) on a fixed outer ring
        ring = QtCore.QRectF(-r - 4, -r - 4, 2 * r + 8, 2 * r + 8)
        p.setPen(QtGui.QPen(QtGui.QColor("#b0b0b0"), 6))
        p.drawArc(ring, int((90 - self.dead_zone_deg) * 16), int(2 * self.dead_zone_deg * 16))
        p.setPen(QtGui.QPen(QtGui.QColor("#c0392b"), 6))
        for sign in (1, -1):
            start = 90 + sign * self.alpha_max_deg
            p.drawArc(ring, int((start - 1.5) * 16), 3 * 16)
        # the wheel itself, rotated (Qt rotates clockwise for positive angles)
        p.save()
        p.rotate(-self._angle)
        p.setPen(QtGui.QPen(QtGui.QColor("#2c3e50"), max(6.0, r / 7)))
        p.drawEllipse(QtCore.QPointF(0, 0), r * 0.82, r * 0.82)
        p.setPen(QtGui.QPen(QtGui.QColor("#2c3e50"), max(4.0, r / 10)))
        for spoke in (90, 210, 330):
            a = math.radians(spoke)
            p.drawLine(
                QtCore.QPointF(0, 0), QtCore.QPointF(r * 0.8 * math.cos(a), -r * 0.8 * math.sin(a))
            )
        p.setBrush(QtGui.QColor("#e67e22"))
        p.setPen(QtCore.Qt.PenStyle.NoPen)
        p.drawEllipse(QtCore.QPointF(0, -r * 0.82), r * 0.07, r * 0.07)  # top-centre marker
        p.restore()
        p.setBrush(QtGui.QColor("#ecf0f1"))
        p.setPen(QtGui.QPen(QtGui.QColor("#2c3e50"), 2))
        p.drawEllipse(QtCore.QPointF(0, 0), r * 0.28, r * 0.28)
        p.setPen(QtGui.QColor("#2c3e50"))
        font = p.font()
        font.setPointSizeF(max(8.0, r / 8))
        font.setBold(True)
        p.setFont(font)
        p.drawText(
            QtCore.QRectF(-r, -r * 0.2, 2 * r, r * 0.4),
            QtCore.Qt.AlignmentFlag.AlignCenter,
            f"{self._angle:+.0f}°",
        )
        p.end()
