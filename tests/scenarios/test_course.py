"""Courses: geometry of the layout, the shipped courses, and clear errors for bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.config import ConfigError
from hstv_hil.scenarios.course import CourseConfig, Gate, Segment, lay_out, load_course

SHIPPED = ("slalom", "double-lane-change", "figure-eight", "circuit")


def test_arc_and_lane_change_geometry() -> None:
    """A 90 deg left arc of 20 m ends at (20, 20) heading +y; a 40 m cosine lane change of
    4 m ends 4 m to the side, parallel, with peak curvature 2 (pi/40)^2."""
    c = lay_out(
        CourseConfig(
            name="t",
            segments=(Segment(arc_radius_m=20, angle_deg=90), Segment(straight_m=10)),
            gates=(Gate(kind="start", at_m=1), Gate(kind="finish", at_m=30)),
        )
    )
    end = 20 * math.pi / 2
    x, y = (np.interp(end, c.station_m, c.xy[:, k]) for k in (0, 1))
    assert (x, y) == pytest.approx((20, 20), abs=1e-3)
    i = c.index_at(end)
    assert c.heading_rad[i + 4] == pytest.approx(math.pi / 2, abs=1e-3)
    assert np.median(c.curvature_1_m[10:100]) == pytest.approx(1 / 20, rel=1e-3)
    lc = lay_out(
        CourseConfig(
            name="t",
            segments=(Segment(shift_m=40, offset_m=4),),
            gates=(Gate(kind="start", at_m=1), Gate(kind="finish", at_m=30)),
        )
    )
    assert lc.xy[-1] == pytest.approx([40, 4], abs=0.01)
    assert lc.heading_rad[-2] == pytest.approx(0, abs=2e-3)
    assert np.max(np.abs(lc.curvature_1_m)) == pytest.approx(2 * (math.pi / 40) ** 2, rel=0.02)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_courses_load(name: str) -> None:
    c = load_course(name)
    assert c.length_m > 150 and len(c.gates) >= 2
    assert np.all(np.abs(np.diff(c.station_m)) <= 0.25 + 1e-9)
    if c.closed:  # ends where it starts
        assert np.hypot(*(c.xy[-1] - c.xy[0])) < 0.5


def test_circuit_and_lane_change_are_what_they_say() -> None:
    circuit = load_course("circuit")
    radii = sorted({round(1 / abs(k)) for k in circuit.curvature_1_m if abs(k) > 0.01})
    assert {20, 25, 30} <= set(radii) and 300 < circuit.length_m < 600
    dlc = load_course("double-lane-change")
    widths = sorted({round(2 * g.half_width_m, 2) for g in dlc.gates})
    assert widths == [3.64, 3.95, 4.25]  # ISO 3888-1 for W = 3.08 m


def write(tmp_path: Path, text: str) -> str:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return str(p)


BASE = """
name = "t"
segments = [{ straight_m = 100.0 }]
gates = [{ kind = "start", at_m = 10.0 }, { kind = "finish", at_m = 90.0 }]
"""


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("{ straight_m = 100.0 }", "{ straight_m = 100.0, arc_radius_m = 5.0 }"), "exactly one"),
        (("{ straight_m = 100.0 }", "{ arc_radius_m = 5.0 }"), "needs angle_deg"),
        (('kind = "start"', 'kind = "split"'), "an open course needs 1 'start'"),
        (('kind = "start"', 'kind = "bogus"'), "must be one of"),
        (("at_m = 90.0", "at_m = 190.0"), "beyond the lane's end"),
        (("at_m = 90.0", "at_m = 90.0, offset_m = 30.0"), "outside the lane"),
        (("at_m = 90.0", "at = [90.0, 40.0]"), "not beside the lane|outside the lane"),
        (("at_m = 90.0", "at_m = 90.0, at = [90.0, 0.0]"), "either at"),
        (('name = "t"', 'name = "t"\nclosed = true'), "a closed course needs 1 'start-finish'"),
        (('name = "t"', 'name = "t"\ncolour = "red"'), "unknown key"),
        (('name = "t"', 'name = "t"\ncones = [[1.0]]'), r"must be \[x, y\]"),
        (('name = "t"', 'name = "t"\nspeed_kmh = -3.0'), "must be > 0"),
    ],
)
def test_bad_courses_are_refused(tmp_path: Path, change: tuple[str, str], message: str) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        load_course(write(tmp_path, BASE.replace(*change, 1)))
    assert "c.toml" in str(err.value)


def test_a_circuit_that_does_not_close_is_refused(tmp_path: Path) -> None:
    text = """
name = "t"
closed = true
segments = [{ straight_m = 50.0 }, { arc_radius_m = 10.0, angle_deg = 180.0 }]
gates = [{ kind = "start-finish", at_m = 10.0 }]
"""
    with pytest.raises(ConfigError, match=r"ends 53\.85 m from its start"):
        load_course(write(tmp_path, text))


def test_unknown_course_lists_the_shipped_ones() -> None:
    with pytest.raises(ConfigError, match="known: circuit, double-lane-change"):
        load_course("nurburgring")
