"""The driver's view, painted with QPainter (renders headless, no OpenGL): the ground grid
streaming past, the lane, cones that fall over when hit, gates on posts, the hull and both
tracks with their treads moving at each track's speed, the path behind and the curvature
preview ahead. The chase camera looks in perspective from behind and above; the heading-up
camera from straight above with the whole scene turned so that the vehicle points up; the
follow camera from straight above, north up, with room ahead (the mouse wheel zooms both)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from hstv_hil.gui.camera import Camera, ChaseCamera, FloatArray, TopDownCamera
from hstv_hil.gui.text import plain
from hstv_hil.gui.view import PREVIEW_S, arc
from hstv_hil.model.params import VehicleParams
from hstv_hil.race.plots import GATE_COLOURS
from hstv_hil.scenarios.course import Course

DRIVER_CAMERAS = ("chase", "heading-up", "follow")
GRID_M = 5.0  # ground grid spacing
GRID_REACH_M = 100.0  # the chase view's grid fades out into the haze by this distance
CONE_HEIGHT_M, CONE_BASE_M = 0.75, 0.2  # a cone's height and base half-width
CONE_FALL_S = 0.35  # a hit cone takes this long to fall
TREAD_PITCH_M = 0.7  # spacing of the marks on a track's top run
POST_HEIGHT_M = 2.2
_SKY, _HAZE = QtGui.QColor("#8fb8de"), QtGui.QColor("#dde7ee")
_GROUND, _LANE = QtGui.QColor("#a9b98c"), QtGui.QColor("#d9d2c0")
_GRID = QtGui.QColor(90, 100, 70, 90)
_HULL, _TRACK = QtGui.QColor("#5d6b3a"), QtGui.QColor("#33363a")
_CONE, _CONE_DOWN = QtGui.QColor("#f07d16"), QtGui.QColor("#b9772f")
# body-frame box faces: corner indices (corners: x +-, y +-, z +- in binary order) and normals
_FACES = (
    ((1, 3, 7, 5), (1, 0, 0)),
    ((0, 4, 6, 2), (-1, 0, 0)),
    ((2, 6, 7, 3), (0, 1, 0)),
    ((0, 1, 5, 4), (0, -1, 0)),
    ((4, 5, 7, 6), (0, 0, 1)),
    ((0, 2, 3, 1), (0, 0, -1)),
)
_LIGHT = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])


def cone_tip(base: FloatArray, since_hit_s: float | None, away_rad: float) -> FloatArray:
    """A cone's tip: straight up while it stands; once hit, falling over in the direction
    away from the vehicle, flat on the ground after CONE_FALL_S."""
    a = (
        0.0
        if since_hit_s is None
        else 0.5 * math.pi * min(1.0, max(0.0, since_hit_s / CONE_FALL_S))
    )
    c, s = math.cos(away_rad), math.sin(away_rad)
    tip: npt.NDArray[np.float64] = base + CONE_HEIGHT_M * np.array(
        [math.sin(a) * c, math.sin(a) * s, math.cos(a)]
    )
    return tip


def _box(length: float, width: float, z0: float, z1: float, dy: float = 0.0) -> FloatArray:
    """The 8 corners of a box in the body frame (index bits: x, y, z)."""
    return np.array(
        [
            [
                (0.5 if i & 1 else -0.5) * length,
                (0.5 if i & 2 else -0.5) * width + dy,
                z1 if i & 4 else z0,
            ]
            for i in range(8)
        ]
    )


def _polygon(px: FloatArray) -> QtGui.QPolygonF:
    return QtGui.QPolygonF([QtCore.QPointF(float(a), float(b)) for a, b in px])


def qpath(px: FloatArray, connect: str | np.ndarray = "all") -> QtGui.QPainterPath:
    """A path through the pixels, numpy to Qt without a Python loop (``connect``: per point,
    whether to go on to the next one)."""
    path: QtGui.QPainterPath = pg.arrayToQPath(px[:, 0], px[:, 1], connect=connect)
    return path


def _pieces(px: FloatArray, size: int) -> QtGui.QPainterPath:
    """Separate polygons of ``size`` points each (they fill one by one)."""
    connect = np.ones(px.shape[0], dtype=np.int32)
    connect[size - 1 :: size] = 0
    return qpath(px, connect)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and end (exclusive) of each run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


class DriverView(QtWidgets.QWidget):
    def __init__(self, vehicle: VehicleParams) -> None:
        super().__init__()
        self.setMinimumSize(320, 240)
        self.setAttribute(QtCore.Qt.WidgetAttribute.WA_OpaquePaintEvent)
        body = vehicle.body
        self._track_len = body.track_base_m + 1.2
        self._track_w = body.track_width_m
        half = body.track_gauge_m / 2
        self._boxes = (  # hull, left track, right track
            (_box(body.hull_length_m, body.track_gauge_m - body.track_width_m, 0.55, 1.8), _HULL),
            (_box(self._track_len, body.track_width_m, 0.0, 1.0, half), _TRACK),
            (_box(self._track_len, body.track_width_m, 0.0, 1.0, -half), _TRACK),
        )
        self._half_gauge, self._hull_len = half, body.hull_length_m
        self.cameras: dict[str, Camera] = {
            "chase": ChaseCamera(),
            "heading-up": TopDownCamera(),
            "follow": TopDownCamera(north_up=True, lag_s=0.5),
        }
        self.camera = "chase"
        self.course: Course | None = None
        self._lane: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.pose = (0.0, 0.0, 0.0)  # x, y, heading
        self._t_s: float | None = None
        self.vx, self.k_req, self.k_act = 0.0, 0.0, 0.0
        self.track_speed_m_s = (0.0, 0.0)  # left, right
        self.tread_m = [0.0, 0.0]  # how far each track has run (the marks' phase)
        self.trail = np.zeros((0, 2))
        self.fallen: dict[int, tuple[float, float]] = {}  # cone -> (time hit, direction)
        self.blind = False

    @property
    def cam(self) -> Camera:
        return self.cameras[self.camera]

    def show_course(self, course: Course) -> None:
        self.course = course
        left, right = course.edges()
        step = 4  # every metre is enough to draw
        self._lane = (course.xy[::step], left[::step], right[::step])
        self.update()

    def set_pose(
        self,
        x: float,
        y: float,
        heading: float,
        t_s: float,
        *,
        vx: float = 0.0,
        k_req: float = 0.0,
        k_act: float = 0.0,
        track_speed_m_s: tuple[float, float] = (0.0, 0.0),
        trail: FloatArray | None = None,
    ) -> None:
        """Where the vehicle is at simulated time t_s; the cameras follow from where they
        were (a reset, t_s going back, puts them straight behind it)."""
        went_back = self._t_s is not None and t_s < self._t_s
        dt = 0.0 if self._t_s is None or went_back else min(t_s - self._t_s, 0.5)
        if went_back:
            for cam in self.cameras.values():
                cam.yaw = None
        self._t_s = t_s
        for cam in self.cameras.values():
            cam.follow(x, y, heading, dt)
        for side in (0, 1):
            self.tread_m[side] += track_speed_m_s[side] * dt
        self.pose, self.vx, self.k_req, self.k_act = (x, y, heading), vx, k_req, k_act
        self.track_speed_m_s = track_speed_m_s
        if trail is not None:
            self.trail = trail
        self.update()

    def mark_cones(self, hit: set[int]) -> None:
        """Cones hit this lap fall over (away from the vehicle), from now on."""
        t = self._t_s or 0.0
        x, y, _ = self.pose
        for i in hit - self.fallen.keys():
            cx, cy = self.course.cones[i] if self.course is not None else (x, y)
            self.fallen[i] = (t, math.atan2(cy - y, cx - x))
        for i in self.fallen.keys() - hit:  # a new lap: stood up again
            del self.fallen[i]
        self.update()

    def wheelEvent(self, event: QtGui.QWheelEvent) -> None:
        cam = self.cam
        if isinstance(cam, TopDownCamera):
            cam.zoom(event.angleDelta().y() / 120)
            self.update()

    # ---- painting ----
    def _project(self, pts: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """Pixels, and which to draw: in front of the camera and not far off the screen (a
        point just past the near plane lands at 1e6 px; clipped, it would bend its lines)."""
        px, ok = self.cam.project(pts, self.width(), self.height())
        ok &= (np.abs(px) < 2e4).all(axis=1)
        return np.where(ok[:, None], px, 0.0), ok

    def _ground(self, xy: FloatArray, z: float = 0.0) -> tuple[FloatArray, np.ndarray]:
        return self._project(np.column_stack([xy, np.full(xy.shape[0], z)]))

    def _near(self, xy: FloatArray, radius: float) -> np.ndarray:
        x, y, _ = self.pose
        return (xy[:, 0] - x) ** 2 + (xy[:, 1] - y) ** 2 < radius**2

    @property
    def _radius_m(self) -> float:
        cam = self.cam
        if isinstance(cam, TopDownCamera):
            return cam.metres_per_height * (0.5 + self.width() / max(self.height(), 1))
        return 180.0

    def paintEvent(self, event: QtGui.QPaintEvent) -> None:
        p = QtGui.QPainter(self)
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        w, h = self.width(), self.height()
        cam = self.cam
        if isinstance(cam, ChaseCamera):
            horizon = round(cam.horizon_px(w, h))  # a whole pixel: no seam
            sky = QtGui.QLinearGradient(0, 0, 0, horizon)
            sky.setColorAt(0, _SKY)
            sky.setColorAt(1, _HAZE)
            p.fillRect(QtCore.QRectF(0, 0, w, horizon), sky)
            ground = QtGui.QLinearGradient(0, horizon, 0, h)
            ground.setColorAt(0, _HAZE)
            ground.setColorAt(0.08, _GROUND)
            p.fillRect(QtCore.QRectF(0, horizon, w, h - horizon), ground)
        else:
            p.fillRect(self.rect(), _GROUND)
        self._paint_grid(p)
        if isinstance(cam, ChaseCamera):
            self._paint_haze(p, cam)
        self._paint_lane(p)
        self._paint_paths(p)
        self._paint_gates(p)
        self._paint_cones(p)
        self._paint_vehicle(p)
        self._paint_track_speeds(p)
        p.end()

    def _paint_grid(self, p: QtGui.QPainter) -> None:
        """Lines every GRID_M metres fixed to the ground: they stream past at the speed."""
        x, y, _ = self.pose
        top_down = isinstance(self.cam, TopDownCamera)
        r = self._radius_m if top_down else GRID_REACH_M + 20.0
        lo_x, lo_y = GRID_M * math.floor((x - r) / GRID_M), GRID_M * math.floor((y - r) / GRID_M)
        ticks_x = np.arange(lo_x, x + r + GRID_M, GRID_M)
        ticks_y = np.arange(lo_y, y + r + GRID_M, GRID_M)
        # in perspective each line in 5 m pieces (clipped piece by piece at the near plane);
        # from above a line stays straight: its two ends are enough
        along = np.array([-r, r]) if top_down else np.arange(-r, r + GRID_M, GRID_M)
        n = along.size
        pts = np.vstack(
            [
                np.column_stack([np.repeat(ticks_x, n), np.tile(y + along, ticks_x.size)]),
                np.column_stack([np.tile(x + along, ticks_y.size), np.repeat(ticks_y, n)]),
            ]
        )
        px, ok = self._ground(pts)
        connect = np.zeros(len(ok), dtype=np.int32)  # to the next point: same line, both seen
        connect[:-1] = ok[:-1] & ok[1:]
        connect[n - 1 :: n] = 0
        path = qpath(px, connect)
        p.setPen(QtGui.QPen(_GRID, 1))
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing, False)  # 1 px: half the cost
        p.drawPath(path)
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing, True)

    def _paint_haze(self, p: QtGui.QPainter, cam: ChaseCamera) -> None:
        """The ground fading into haze with distance: the grid's end (GRID_REACH_M) unseen."""
        w, h = self.width(), self.height()
        horizon = cam.horizon_px(w, h)
        yaw = cam.yaw or 0.0
        ahead = [
            [cam.x + d * math.cos(yaw), cam.y + d * math.sin(yaw), 0.0]
            for d in (GRID_REACH_M, 0.5 * GRID_REACH_M)
        ]
        (_, far_y), (_, mid_y) = self._project(np.array(ahead))[0]
        haze = QtGui.QLinearGradient(0, horizon, 0, mid_y)
        clear = QtGui.QColor(_HAZE)
        clear.setAlpha(0)
        haze.setColorAt(0, _HAZE)
        haze.setColorAt(max(0.05, (far_y - horizon) / max(mid_y - horizon, 1.0)), _HAZE)
        haze.setColorAt(1, clear)
        p.fillRect(QtCore.QRectF(0, horizon, w, mid_y - horizon), haze)

    def _paint_lane(self, p: QtGui.QPainter) -> None:
        if self._lane is None:
            return
        centre, left, right = self._lane
        mask = self._near(centre, self._radius_m)
        pl, okl = self._ground(left)
        pr, okr = self._ground(right)
        mask &= okl & okr
        edge_pen = QtGui.QPen(QtGui.QColor("#f4f1ea"), 2)
        for a, b in _runs(mask):
            if b - a < 2:
                continue
            p.fillPath(qpath(np.vstack([pl[a:b], pr[a:b][::-1]])), _LANE)
            p.setPen(edge_pen)
            p.setBrush(QtCore.Qt.BrushStyle.NoBrush)
            for side in (pl, pr):
                p.drawPath(qpath(side[a:b]))

    def _paint_paths(self, p: QtGui.QPainter) -> None:
        x, y, heading = self.pose
        if self.trail.shape[0] > 1:
            self._ground_line(p, self.trail[-2000:], QtGui.QPen(QtGui.QColor("#7f8c8d"), 2))
        ahead = max(abs(self.vx) * PREVIEW_S, 2.0) * (1 if self.vx >= 0 else -1)
        previews = [(self.k_act, QtGui.QPen(QtGui.QColor("#2980b9"), 3))]
        if not self.blind:
            dashed = QtGui.QPen(QtGui.QColor("#e67e22"), 3, QtCore.Qt.PenStyle.DashLine)
            previews.append((self.k_req, dashed))
        for k, pen in previews:
            self._ground_line(p, arc(x, y, heading, k, ahead), pen)

    def _ground_line(self, p: QtGui.QPainter, xy: FloatArray, pen: QtGui.QPen) -> None:
        px, ok = self._ground(xy, 0.03)
        p.setPen(pen)
        p.setBrush(QtCore.Qt.BrushStyle.NoBrush)
        for a, b in _runs(ok):
            if b - a > 1:
                p.drawPath(qpath(px[a:b]))

    def _paint_gates(self, p: QtGui.QPainter) -> None:
        if self.course is None:
            return
        for gate in self.course.gates:
            posts = np.vstack([gate.left, gate.right])
            if not self._near(posts, self._radius_m).any():
                continue
            colour = QtGui.QColor(GATE_COLOURS[gate.kind])
            base, ok = self._ground(posts, 0.02)
            top, ok_top = self._ground(posts, POST_HEIGHT_M)
            if not (ok.all() and ok_top.all()):
                continue
            p.setPen(QtGui.QPen(colour, 3))
            p.drawLine(QtCore.QPointF(*base[0]), QtCore.QPointF(*base[1]))
            p.setPen(QtGui.QPen(colour, 5 if isinstance(self.cam, ChaseCamera) else 3))
            for i in (0, 1):
                p.drawLine(QtCore.QPointF(*base[i]), QtCore.QPointF(*top[i]))
            if gate.kind in ("start", "finish", "start-finish"):  # a banner between the posts
                p.setPen(QtGui.QPen(colour, 4))
                p.drawLine(QtCore.QPointF(*top[0]), QtCore.QPointF(*top[1]))

    def _paint_cones(self, p: QtGui.QPainter) -> None:
        """Standing: a triangle facing the camera (a disc from above); hit: falling over,
        away from the vehicle, in CONE_FALL_S."""
        if self.course is None or self.course.cones.shape[0] == 0:
            return
        cones = self.course.cones
        near = np.flatnonzero(self._near(cones, self._radius_m))
        if near.size == 0:
            return
        cam, t = self.cam, self._t_s or 0.0
        base = np.column_stack([cones[near], np.zeros(near.size)])
        yaw = cam.yaw or 0.0
        side = np.tile([math.sin(yaw), -math.cos(yaw), 0.0], (near.size, 1))  # across the view
        up = np.tile([0.0, 0.0, CONE_HEIGHT_M], (near.size, 1))
        fallen = np.array([i in self.fallen for i in near], dtype=bool)
        for k in np.flatnonzero(fallen):
            t_hit, away = self.fallen[int(near[k])]
            up[k] = cone_tip(base[k], t - t_hit, away) - base[k]
            side[k] = [-math.sin(away), math.cos(away), 0.0]
        outline = np.stack(
            [
                base - CONE_BASE_M * side,
                base + CONE_BASE_M * side,
                base + up,
                base - CONE_BASE_M * side,
            ],
            axis=1,
        )  # (n, 4, 3): a closed triangle each
        px, ok = self._project(outline.reshape(-1, 3))
        px, seen = px.reshape(-1, 4, 2), ok.reshape(-1, 4).all(axis=1)
        p.setPen(QtGui.QPen(QtGui.QColor("#7a3b0c"), 1))
        groups = [(fallen, _CONE_DOWN)]
        if isinstance(cam, TopDownCamera):  # standing cones from above: discs
            radius = max(2.5, 1.6 * CONE_BASE_M * self.height() / cam.metres_per_height)
            p.setBrush(_CONE)
            for k in np.flatnonzero(~fallen):
                p.drawEllipse(QtCore.QPointF(*px[k, 0:2].mean(axis=0)), radius, radius)
        else:
            groups.append((~fallen, _CONE))
        for which, colour in groups:
            sel = px[which & seen]
            if sel.shape[0]:
                p.setBrush(colour)
                p.drawPath(_pieces(sel.reshape(-1, 2), 4))

    def _paint_vehicle(self, p: QtGui.QPainter) -> None:
        x, y, heading = self.pose
        c, s = math.cos(heading), math.sin(heading)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        cam = self.cam
        boxes = []
        for corners, colour in self._boxes:
            world = corners @ rot.T + np.array([x, y, 0.0])
            boxes.append((float(cam.distance_m(world.mean(axis=0)[None, :])[0]), world, colour))
        p.setPen(QtGui.QPen(QtGui.QColor("#1d2024"), 1))
        for _, world, colour in sorted(boxes, key=lambda b: -b[0]):
            px, ok = self._project(world)
            if not ok.all():
                continue
            for idx, normal in _FACES:
                n = rot @ np.array(normal, dtype=float)
                if not cam.faces_camera(n, world[list(idx)].mean(axis=0)):
                    continue
                shade = 0.55 + 0.45 * max(0.0, float(n @ _LIGHT))
                p.setBrush(colour.lighter(int(60 + 80 * shade)))
                p.drawPolygon(_polygon(px[list(idx)]))
        self._paint_treads(p, rot, np.array([x, y, 0.0]))
        nose = np.array(
            [
                [self._hull_len / 2 - 1.0, 0.5, 1.81],
                [self._hull_len / 2 - 0.1, 0.0, 1.81],
                [self._hull_len / 2 - 1.0, -0.5, 1.81],
            ]
        )
        px, ok = self._project(nose @ rot.T + np.array([x, y, 0.0]))
        if ok.all():
            p.setBrush(QtGui.QColor("#c0392b"))
            p.drawPolygon(_polygon(px))

    def _paint_treads(self, p: QtGui.QPainter, rot: FloatArray, at: FloatArray) -> None:
        """Marks across each track's top run, moving forward at that track's speed."""
        marks = np.arange(int(self._track_len / TREAD_PITCH_M) + 1)
        p.setPen(QtGui.QPen(QtGui.QColor("#9a9c9e"), 2))
        for side, dy in ((0, self._half_gauge), (1, -self._half_gauge)):
            xs = (
                marks * TREAD_PITCH_M + self.tread_m[side]
            ) % self._track_len - self._track_len / 2
            ends = [
                np.column_stack(
                    [xs, np.full_like(xs, dy + e * self._track_w / 2), np.full_like(xs, 1.01)]
                )
                for e in (-1, 1)
            ]
            a, ok_a = self._project(ends[0] @ rot.T + at)
            b, ok_b = self._project(ends[1] @ rot.T + at)
            for k in np.flatnonzero(ok_a & ok_b):
                p.drawLine(QtCore.QPointF(*a[k]), QtCore.QPointF(*b[k]))

    def _paint_track_speeds(self, p: QtGui.QPainter) -> None:
        left, right = (3.6 * v for v in self.track_speed_m_s)
        text = f"track L {plain(left, 1, 5)} km/h     R {plain(right, 1, 5)} km/h"
        p.setPen(QtGui.QColor("#1d2024"))
        font = p.font()
        font.setPointSize(10)
        font.setBold(True)
        p.setFont(font)
        rect = QtCore.QRectF(0, self.height() - 26, self.width(), 22)
        p.drawText(rect, QtCore.Qt.AlignmentFlag.AlignHCenter, text)
