"""The calibration's slip map: bilinear between its points, continued beyond them, checked."""

from __future__ import annotations

import dataclasses
import math

import pytest

from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import GearSlipMap, load_calibration

SPEEDS = (2.0, 4.0, 8.0)
CURVATURES = (0.01, 0.02, 0.05, 0.1)


def plane(v: float, k: float) -> float:
    """Bilinear in (v, k) on every cell: interpolation must give it exactly (to rounding)."""
    return 1.2 + 0.01 * v - 0.8 * k + 0.05 * v * k


def table() -> GearSlipMap:
    values = tuple(plane(v, k) for v in SPEEDS for k in CURVATURES)
    return GearSlipMap("2", SPEEDS, CURVATURES, values)


@pytest.mark.parametrize("v", [2.0, 2.7, 4.0, 5.9, 8.0])
@pytest.mark.parametrize("k", [0.01, 0.013, 0.02, 0.049, 0.07, 0.1])
def test_inside_the_map_it_is_bilinear(v: float, k: float) -> None:
    assert table().at(v, k) == pytest.approx(plane(v, k), rel=1e-12)


def test_outside_the_map_the_edge_is_held() -> None:
    m = table()
    assert m.at(0.0, 0.0) == pytest.approx(plane(2.0, 0.01))
    assert m.at(20.0, 0.5) == pytest.approx(plane(8.0, 0.1))
    assert m.at(5.0, 1.0) == pytest.approx(plane(5.0, 0.1))
    assert m.at(math.nan, 0.05) == pytest.approx(plane(2.0, 0.05))  # a lost signal: a number


@pytest.mark.parametrize(("v", "k", "edge_v", "edge_k"), [(1.0, 0.04, 2.0, 0.01),
                         (1.5, 0.08, 2.0, 0.045), (10.0, 0.032, 8.0, 0.05)])  # fmt: skip
def test_beyond_its_speeds_the_map_is_read_at_the_same_lateral_acceleration(
    v: float, k: float, edge_v: float, edge_k: float
) -> None:
    """v^2 k kept: at 1 m/s and 0.04 1/m the map is read at 2 m/s and 0.01 1/m."""
    assert edge_v**2 * edge_k == pytest.approx(v**2 * k)
    assert table().at(v, k) == pytest.approx(plane(edge_v, edge_k), rel=1e-12)


def test_the_calibration_looks_up_by_gear_and_magnitude() -> None:
    cal = dataclasses.replace(load_calibration("hstv-18t"), slip_map=(table(),))
    assert cal.slip_factor("2", -3.0, -0.03) == pytest.approx(plane(3.0, 0.03))
    assert cal.slip_factor("1", 3.0, 0.03) == 1.0  # an unmapped gear: Eq. 13 alone
    assert cal.slip_factor("R", 3.0, 0.03) == 1.0
    assert cal.slip_factor("N", 3.0, 0.03) == 1.0
    reverse = dataclasses.replace(table(), gear="R")
    cal = dataclasses.replace(cal, slip_map=(table(), reverse))
    assert cal.slip_factor("R", -3.0, 0.03) == pytest.approx(plane(3.0, 0.03))  # backwards


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"speed_m_s": (2.0,)}, "speed_m_s has 1 points"),
        ({"curvature_1_m": (0.01, 0.05, 0.02, 0.1)}, "curvature_1_m must be increasing"),
        ({"correction": (1.0,) * 11}, "correction has 11 values, need 3 x 4 = 12"),
        ({"speed_m_s": tuple(float(i) for i in range(9))}, "2 .. 8 allowed"),
    ],
)
def test_a_bad_map_is_refused(change: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        dataclasses.replace(table(), **change)


def test_a_map_for_a_gear_the_calibration_has_not_is_refused() -> None:
    cal = load_calibration("hstv-18t")
    with pytest.raises(ConfigError, match=r"gear '5': not a gear that drives \(1, 2, 3, 4, R\)"):
        dataclasses.replace(cal, slip_map=(dataclasses.replace(table(), gear="5"),))
    with pytest.raises(ConfigError, match="mapped twice"):
        dataclasses.replace(cal, slip_map=(table(), table()))
