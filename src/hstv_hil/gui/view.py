"""The map (camera ``fixed``): top-down in world axes (metres), the whole course in view, the
hull and both tracks to scale, the path trail, and the paths the required and the actual
curvature predict for the next seconds; the mouse zooms and pans. The cameras that follow
the vehicle (chase, heading-up, follow) are in driver_view.py."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pyqtgraph as pg
from PySide6 import QtCore

from hstv_hil.model.params import VehicleParams
from hstv_hil.race.plots import GATE_COLOURS
from hstv_hil.scenarios.course import Course

MAP_CAMERAS = ("fixed",)
PREVIEW_S = 4.0
FloatArray = npt.NDArray[np.float64]


def _outline(length: float, width: float, dx: float = 0.0, dy: float = 0.0) -> FloatArray:
    """A closed rectangle in the body frame (x forward, y left)."""
    xs = np.array([1, 1, -1, -1, 1]) * length / 2 + dx
    ys = np.array([1, -1, -1, 1, 1]) * width / 2 + dy
    return np.column_stack([xs, ys])


def arc(x: float, y: float, heading: float, k: float, length: float) -> FloatArray:
    """Points along a path of constant curvature k from the pose, `length` metres long."""
    s = np.linspace(0.0, length, 40)
    if abs(k) < 1e-6:
        return np.column_stack([x + s * math.cos(heading), y + s * math.sin(heading)])
    th = heading + k * s
    return np.column_stack(
        [x + (np.sin(th) - math.sin(heading)) / k, y - (np.cos(th) - math.cos(heading)) / k]
    )


class VehicleView(pg.PlotWidget):
    def __init__(self, vehicle: VehicleParams) -> None:
        super().__init__()
        self.setAspectLocked(True)
        self.showGrid(x=True, y=True, alpha=0.25)
        self.setLabel("bottom", "x", units="m")
        self.setLabel("left", "y", units="m")
        self.setBackground("#fbfbf8")
        body = vehicle.body
        length = body.hull_length_m
        self._hull = _outline(length, body.track_gauge_m - body.track_width_m)
        half = body.track_gauge_m / 2
        track_len = body.track_base_m + 1.2
        self._tracks = (
            _outline(track_len, body.track_width_m, dy=half),
            _outline(track_len, body.track_width_m, dy=-half),
        )
        self._nose = np.array(
            [[length / 2 - 0.8, 0.6], [length / 2, 0.0], [length / 2 - 0.8, -0.6]]
        )
        self.trail = self.plot(pen=pg.mkPen("#7f8c8d", width=2))
        self.required = self.plot(
            pen=pg.mkPen("#e67e22", width=2, style=QtCore.Qt.PenStyle.DashLine)
        )
        self.actual = self.plot(pen=pg.mkPen("#2980b9", width=2))
        self.hull = self.plot(pen=pg.mkPen("#2c3e50", width=2), fillLevel=None)
        self.track_items = [self.plot(pen=pg.mkPen("#34495e", width=3)) for _ in range(2)]
        self.nose = self.plot(pen=pg.mkPen("#c0392b", width=2))
        self.legend = self.addLegend(offset=(10, 10))
        self.legend.addItem(self.required, "required curvature, next 4 s")
        self.legend.addItem(self.actual, "actual curvature, next 4 s")
        self.course_range: tuple[float, float, float, float] | None = None
        self.setXRange(-30, 30)
        self.setYRange(-30, 30)

    def set_blind(self, on: bool) -> None:
        """No required-curvature preview: with the hard link it would stay straight whatever
        the wheel does, and its length per degree tells the laws apart."""
        self.required.setVisible(not on)
        if on:
            self.legend.removeItem(self.required)
        elif self.legend.getLabel(self.required) is None:
            self.legend.addItem(self.required, "required curvature, next 4 s")

    def show_course(self, course: Course) -> None:
        """Lane edges, gates (coloured by kind) and cones, under the vehicle."""
        for edge in course.edges():
            if course.closed:
                edge = np.vstack([edge, edge[:1]])
            self.addItem(pg.PlotDataItem(edge[:, 0], edge[:, 1], pen=pg.mkPen("#95a5a6")))
        for gate in course.gates:
            xs, ys = zip(gate.left, gate.right, strict=True)
            self.addItem(pg.PlotDataItem(xs, ys, pen=pg.mkPen(GATE_COLOURS[gate.kind], width=4)))
        self.cones = pg.ScatterPlotItem(
            course.cones[:, 0], course.cones[:, 1], size=7, brush=pg.mkBrush("#e67e22"), pen=None
        )
        self.addItem(self.cones)
        for item in (self.trail, self.hull, self.nose, *self.track_items):
            item.setZValue(10)  # the vehicle over the course
        (x0, y0), (x1, y1) = course.xy.min(axis=0), course.xy.max(axis=0)
        self.course_range = (x0 - 10, x1 + 10, y0 - 10, y1 + 10)

    def frame_course(self) -> None:
        """The whole course in view (the fixed camera, when a course is shown)."""
        if self.course_range is not None:
            x0, x1, y0, y1 = self.course_range
            self.setXRange(x0, x1)
            self.setYRange(y0, y1)

    def mark_cones(self, hit: set[int]) -> None:
        """Cones hit this lap drawn knocked over (grey)."""
        n = len(self.cones.data)
        brushes = [pg.mkBrush("#7f8c8d" if i in hit else "#e67e22") for i in range(n)]
        self.cones.setBrush(brushes)

    def _place(self, shape: FloatArray, x: float, y: float, heading: float) -> FloatArray:
        c, s = math.cos(heading), math.sin(heading)
        return np.column_stack(
            [x + c * shape[:, 0] - s * shape[:, 1], y + s * shape[:, 0] + c * shape[:, 1]]
        )

    def update_pose(
        self,
        trail_x: FloatArray,
        trail_y: FloatArray,
        heading: float,
        speed: float,
        k_req: float,
        k_act: float,
    ) -> None:
        x, y = float(trail_x[-1]), float(trail_y[-1])
        self.trail.setData(trail_x, trail_y)
        for item, shape in ((self.hull, self._hull), (self.nose, self._nose)):
            pts = self._place(shape, x, y, heading)
            item.setData(pts[:, 0], pts[:, 1])
        for item, shape in zip(self.track_items, self._tracks, strict=True):
            pts = self._place(shape, x, y, heading)
            item.setData(pts[:, 0], pts[:, 1])
        ahead = max(abs(speed) * PREVIEW_S, 2.0) * (1 if speed >= 0 else -1)
        for item, k in ((self.required, k_req), (self.actual, k_act)):
            pts = arc(x, y, heading, k, ahead)
            item.setData(pts[:, 0], pts[:, 1])
