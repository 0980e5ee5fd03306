"""Race courses (``configs/courses/*.toml``): a lane built from segments, gates, cones.

The lane centre is laid like a model railway, from the start pose (origin, heading +x)::

    segments = [
      { straight_m = 30 },                       # along the present heading
      { arc_radius_m = 25, angle_deg = 90 },     # a bend, + = left
      { shift_m = 40, offset_m = 4.8 },          # a cosine lane change, + = left
    ]

and resampled every 0.25 m. Gates sit across the lane at a distance along it (``at_m``);
cones at fixed positions (``cones = [[x, y], ...]``) or in rows along a lane edge
(``[[cone_lines]]``). A closed course (a circuit) must end where it starts, with the same
heading, and has one ``start-finish`` gate; an open one has one ``start`` and one ``finish``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError, build, resolve, spec

FloatArray = npt.NDArray[np.float64]
SAMPLE_M = 0.25  # spacing of the resampled lane centre
GATE_KINDS = ("start", "finish", "start-finish", "split", "gate")
CLOSURE_TOLERANCE_M = 0.5
CLOSURE_TOLERANCE_DEG = 2.0


@dataclass(frozen=True)
class Segment:
    straight_m: float = spec("m", gt=0, default=0.0)
    arc_radius_m: float = spec("m", gt=0, default=0.0)
    angle_deg: float = spec("deg", ge=-720, le=720, default=0.0, doc="arc: + = left")
    shift_m: float = spec("m", gt=0, default=0.0, doc="lane change: length along the heading")
    offset_m: float = spec("m", ge=-100, le=100, default=0.0, doc="lane change: + = left")
    width_m: float = spec("m", gt=0, default=0.0, doc="lane width here; 0 = the course's")
    cones: str = spec(default="", doc="cones along the edge(s) here: left | right | both")
    cone_spacing_m: float = spec("m", gt=0, default=5.0)

    def __post_init__(self) -> None:
        if self.cones not in ("", "left", "right", "both"):
            raise ConfigError(f"cones = {self.cones!r}: must be left, right or both")
        kinds = [k for k in ("straight_m", "arc_radius_m", "shift_m") if getattr(self, k) > 0]
        if len(kinds) != 1:
            raise ConfigError(
                "a segment is exactly one of straight_m, arc_radius_m (+ angle_deg), "
                f"shift_m (+ offset_m); got {kinds or 'none'}"
            )
        if self.arc_radius_m > 0 and self.angle_deg == 0:
            raise ConfigError("an arc needs angle_deg (non-zero, + = left)")


@dataclass(frozen=True)
class Gate:
    kind: str = spec(doc=" | ".join(GATE_KINDS))
    at: tuple[float, ...] = spec("m", default=(), doc="[x, y] of the gate's centre, or")
    at_m: float | None = spec("m", ge=0, default=None, doc="distance along the lane centre")
    offset_m: float = spec("m", default=0.0, doc="with at_m: centre left of the lane centre")
    width_m: float = spec("m", gt=0, default=0.0, doc="0 = the lane's width there")
    name: str = spec(default="")

    def __post_init__(self) -> None:
        if self.kind not in GATE_KINDS:
            raise ConfigError(f"kind = {self.kind!r}: must be one of {', '.join(GATE_KINDS)}")
        if (len(self.at) == 2) == (self.at_m is not None) or len(self.at) not in (0, 2):
            raise ConfigError("a gate needs either at = [x, y] or at_m (distance along the lane)")


@dataclass(frozen=True)
class Penalties:
    cone_s: float = spec("s", ge=0, default=2.0, doc="per cone hit")
    gate_missed_s: float = spec("s", ge=0, default=10.0, doc="per gate missed")
    off_course_s_per_s: float = spec("s/s", ge=0, default=1.0, doc="per second off the lane")


@dataclass(frozen=True)
class CourseConfig:
    name: str = spec()
    description: str = spec(default="")
    closed: bool = spec(default=False, doc="a circuit: laps follow each other")
    gear: str = spec(default="3", doc="the gear the course is driven in")
    speed_kmh: float = spec("km/h", gt=0, le=80, default=25.0, doc="start and top speed")
    lane_width_m: float = spec("m", gt=0, default=8.0)
    cone_radius_m: float = spec("m", gt=0, default=0.15)
    time_limit_s: float = spec("s", gt=0, default=300.0, doc="a lap not finished by then: DNF")
    segments: tuple[Segment, ...] = spec(default=())
    gates: tuple[Gate, ...] = spec(default=())
    cones: tuple[tuple[float, ...], ...] = spec("m", default=(), doc="[[x, y], ...]")
    penalties: Penalties = spec(default=Penalties())

    def __post_init__(self) -> None:
        if not self.segments:
            raise ConfigError("segments: the course needs at least one segment")
        for i, cone in enumerate(self.cones):
            if len(cone) != 2:
                raise ConfigError(f"cones[{i}] = {list(cone)}: must be [x, y] in metres")
        kinds = [g.kind for g in self.gates]
        counts = {k: kinds.count(k) for k in ("start", "finish", "start-finish")}
        want = (
            {"start": 0, "finish": 0, "start-finish": 1}
            if self.closed
            else {"start": 1, "finish": 1, "start-finish": 0}
        )
        if counts != want:
            need = (
                "a closed course needs 1 'start-finish' gate and no 'start' or 'finish'"
                if self.closed
                else "an open course needs 1 'start' and 1 'finish' gate, no 'start-finish'"
            )
            has = ", ".join(f"{n} {k!r}" for k, n in counts.items())
            raise ConfigError(f"gates: {need}; has {has}")


@dataclass(frozen=True)
class GateGeometry:
    kind: str
    name: str
    at_m: float
    offset_m: float
    half_width_m: float
    left: FloatArray  # post positions, for drawing
    right: FloatArray


@dataclass(frozen=True)
class Course:
    """A course laid out: the lane centre every SAMPLE_M metres, its gates and cones."""

    config: CourseConfig
    xy: FloatArray  # (n, 2) lane centre
    station_m: FloatArray  # (n,) distance along it
    heading_rad: FloatArray  # (n,) unwrapped
    curvature_1_m: FloatArray  # (n,)
    half_width_m: FloatArray  # (n,)
    gates: tuple[GateGeometry, ...]
    cones: FloatArray  # (m, 2)
    length_m: float

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def closed(self) -> bool:
        return self.config.closed

    def edges(self) -> tuple[FloatArray, FloatArray]:
        """Left and right lane edges, (n, 2) each."""
        normal = np.column_stack([-np.sin(self.heading_rad), np.cos(self.heading_rad)])
        w = self.half_width_m[:, None]
        return self.xy + w * normal, self.xy - w * normal

    def index_at(self, station_m: float) -> int:
        s = station_m % self.length_m if self.closed else station_m
        return min(max(round(s / SAMPLE_M), 0), int(self.xy.shape[0]) - 1)

    def start_pose(self) -> tuple[float, float, float]:
        """x, y, heading where the vehicle starts (station 0)."""
        return float(self.xy[0, 0]), float(self.xy[0, 1]), float(self.heading_rad[0])

    def locate(self, x: float, y: float, hint: int | None = None) -> tuple[int, float, float]:
        """(index, station, lateral offset + = left) of the nearest lane-centre point, looked
        for within 40 m of ``hint`` (where the path crosses or touches itself, the nearest
        point of the whole course may belong to another part of the lap)."""
        n = self.xy.shape[0]
        window = int(40.0 / SAMPLE_M)
        if hint is None:
            lo, hi = 0, n
        else:
            lo, hi = hint - window, hint + window + 1
            if not self.closed:
                lo, hi = max(lo, 0), min(hi, n)
        if lo >= 0 and hi <= n:  # a slice (a view): the common case, and cheap
            near = self.xy[lo:hi]
            i = lo + int(np.argmin((near[:, 0] - x) ** 2 + (near[:, 1] - y) ** 2))
        else:  # the window wraps round a circuit's start
            idx = np.arange(lo, hi) % n
            d2 = (self.xy[idx, 0] - x) ** 2 + (self.xy[idx, 1] - y) ** 2
            i = int(idx[int(np.argmin(d2))])
        th = self.heading_rad[i]
        dx, dy = x - self.xy[i, 0], y - self.xy[i, 1]
        along = dx * math.cos(th) + dy * math.sin(th)
        lateral = -dx * math.sin(th) + dy * math.cos(th)
        return i, float(self.station_m[i] + along), float(lateral)


def _lay_out(segments: tuple[Segment, ...]) -> tuple[FloatArray, list[int]]:
    """Dense points of the lane centre (not yet evenly spaced), and where each segment ends."""
    points = [np.zeros((1, 2))]
    ends, count = [], 1
    x, y, th = 0.0, 0.0, 0.0
    fine = SAMPLE_M / 4
    for seg in segments:
        if seg.straight_m > 0:
            u = np.linspace(0, seg.straight_m, max(int(seg.straight_m / fine), 2))[1:]
            local = np.column_stack([u, np.zeros_like(u)])
            dth = 0.0
        elif seg.arc_radius_m > 0:
            r, ang = seg.arc_radius_m, math.radians(seg.angle_deg)
            phi = np.linspace(0, ang, max(int(r * abs(ang) / fine), 2))[1:]
            side = math.copysign(1.0, ang)
            local = np.column_stack([r * np.sin(np.abs(phi)), side * r * (1 - np.cos(phi))])
            dth = ang
        else:
            u = np.linspace(0, seg.shift_m, max(int(seg.shift_m / fine), 2))[1:]
            v = 0.5 * seg.offset_m * (1 - np.cos(np.pi * u / seg.shift_m))
            local = np.column_stack([u, v])
            dth = 0.0
        c, s = math.cos(th), math.sin(th)
        world = np.column_stack(
            [x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]]
        )
        points.append(world)
        count += world.shape[0]
        ends.append(count - 1)
        x, y, th = float(world[-1, 0]), float(world[-1, 1]), th + dth
    return np.vstack(points), ends


def lay_out(config: CourseConfig, source: str = "<course>") -> Course:
    """Lay the course out and check that it is drivable as written."""
    dense, ends = _lay_out(config.segments)
    chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))])
    length = float(chord[-1])
    if config.closed:
        heading_end = math.atan2(dense[-1, 1] - dense[-2, 1], dense[-1, 0] - dense[-2, 0])
        gap = float(np.hypot(*dense[-1]))
        turn = math.degrees(math.remainder(heading_end, 2 * math.pi))
        if gap > CLOSURE_TOLERANCE_M or abs(turn) > CLOSURE_TOLERANCE_DEG:
            raise ConfigError(
                f"{source}: closed = true but the lane ends {gap:.2f} m from its start with a "
                f"heading {turn:+.1f} deg off (allowed {CLOSURE_TOLERANCE_M} m, "
                f"{CLOSURE_TOLERANCE_DEG} deg): check segments"
            )
        station = np.arange(0.0, length - 0.5 * SAMPLE_M, SAMPLE_M)
    else:
        station = np.arange(0.0, length + 0.5 * SAMPLE_M, SAMPLE_M)
    xy = np.column_stack(
        [np.interp(station, chord, dense[:, 0]), np.interp(station, chord, dense[:, 1])]
    )
    nxt = np.roll(xy, -1, axis=0) if config.closed else np.vstack([xy[1:], 2 * xy[-1] - xy[-2]])
    heading = np.unwrap(np.arctan2(nxt[:, 1] - xy[:, 1], nxt[:, 0] - xy[:, 0]))
    curvature = np.gradient(heading, SAMPLE_M)
    # per segment: its stretch of the lane, its width, its edge cones
    bounds = np.concatenate([[0.0], chord[ends]])
    half = np.full(station.shape, 0.5 * config.lane_width_m)
    for seg, a, b in zip(config.segments, bounds[:-1], bounds[1:], strict=True):
        if seg.width_m > 0:
            half[(station >= a - 1e-9) & (station <= b + 1e-9)] = 0.5 * seg.width_m
    course = Course(config, xy, station, heading, curvature, half, (), np.zeros((0, 2)), length)
    cones = [np.asarray(config.cones, dtype=float).reshape(-1, 2)]
    left, right = course.edges()
    for seg, a, b in zip(config.segments, bounds[:-1], bounds[1:], strict=True):
        if seg.cones:
            inside = np.flatnonzero((station >= a - 1e-9) & (station <= b + 1e-9))
            stride = max(round(seg.cone_spacing_m / SAMPLE_M), 1)
            idx = np.unique(np.append(inside[::stride], inside[-1:]))  # both ends coned
            sides = {"left": (left,), "right": (right,), "both": (left, right)}[seg.cones]
            cones.extend(edge[idx] for edge in sides)
    gates = sorted(
        (_gate(course, g, i, source) for i, g in enumerate(config.gates)), key=lambda g: g.at_m
    )
    return replace(course, gates=tuple(gates), cones=np.vstack(cones))


def _gate(course: Course, g: Gate, i: int, source: str) -> GateGeometry:
    where = f"{source}: gates[{i}]"
    if g.at_m is not None:
        if g.at_m > course.length_m:
            raise ConfigError(
                f"{where}.at_m = {g.at_m}: beyond the lane's end ({course.length_m:.1f} m)"
            )
        k, at_m, offset = course.index_at(g.at_m), g.at_m, g.offset_m
    else:
        k, at_m, offset = course.locate(g.at[0], g.at[1])
        if abs(at_m - course.station_m[k]) > SAMPLE_M:
            raise ConfigError(f"{where}.at = {list(g.at)}: not beside the lane")
    # at a segment boundary the narrower lane counts (the sample may fall either side)
    near = slice(max(k - 2, 0), k + 3)
    half = 0.5 * g.width_m if g.width_m > 0 else float(course.half_width_m[near].min())
    if abs(offset) > course.half_width_m[k] + half:
        raise ConfigError(f"{where}: {abs(offset):.1f} m off the lane centre: outside the lane")
    th = course.heading_rad[k]
    normal = np.array([-math.sin(th), math.cos(th)])
    centre = course.xy[k] + offset * normal
    name = g.name or (g.kind if g.kind != "gate" else f"gate {i + 1}")
    return GateGeometry(
        g.kind,
        name,
        float(course.station_m[k]),
        offset,
        half,
        centre + half * normal,
        centre - half * normal,
    )


def load_course(name_or_path: str) -> Course:
    return course_from_text(*_read(name_or_path))


def course_text(name_or_path: str) -> str:
    """The course file's text (a campaign keeps its own copy), checked by laying it out."""
    text, source = _read(name_or_path)
    course_from_text(text, source)
    return text


def course_from_text(text: str, source: str) -> Course:
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    return lay_out(build(CourseConfig, table, source), source)


def _read(name_or_path: str) -> tuple[str, str]:
    path = resolve("courses", name_or_path)
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read: {exc}") from None
