"""The slip map's envelope (verify/envelope.py) on vehicles nobody here chose: random
vehicles from the documented box (verify/generate.py), drawn by hypothesis on every run."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hstv_hil.closedloop import calibration_from_vehicle
from hstv_hil.control.calibration import SLIP_MAP_MAX_POINTS
from hstv_hil.model.params import GRAVITY_M_S2, RPM
from hstv_hil.verify.calibrate import _slip_map
from hstv_hil.verify.envelope import envelope
from hstv_hil.verify.generate import random_vehicle

K_MAX_LAW = 0.1  # the paper's law's full lock (configs/controller/paper.toml)


def _speed(cal: object, gear: str, rpm: float) -> float:
    """Rolling speed from Eqs. 5-8 written out here: carrier = engine / i_GB, wheels' mean
    = carrier (k + 1) / (k i_FD), speed = that x r."""
    k, i_fd = cal.planetary_k, cal.final_drive_ratio  # type: ignore[attr-defined]
    carrier = rpm * RPM / cal.gear_ratios[gear]  # type: ignore[attr-defined]
    return carrier * (k + 1) / (k * i_fd) * cal.drive_wheel_radius_m  # type: ignore[attr-defined]


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=30, deadline=None)
def test_every_gear_gets_a_map_of_turns_it_can_make(seed: int) -> None:
    vehicle = random_vehicle(seed)
    cal = calibration_from_vehicle(vehicle)
    lateral = 0.6 * vehicle.soil.mu_y_max * GRAVITY_M_S2
    tr, en = vehicle.transmission, vehicle.engine
    envelopes = envelope(vehicle, cal, K_MAX_LAW)
    assert [e.gear for e in envelopes] == [*vehicle.forward_gears, "R"]
    for env in envelopes:
        speeds, ks = [abs(v) for v in env.speeds_m_s], env.curvatures_1_m
        assert 2 <= len(speeds) <= SLIP_MAP_MAX_POINTS and 2 <= len(ks) <= SLIP_MAP_MAX_POINTS
        assert all(b > a for a, b in itertools.pairwise(speeds))
        assert all(b > a for a, b in itertools.pairwise(ks))
        clutch = 0.5 * (tr.clutch_engage_start_rpm + tr.clutch_engage_full_rpm)
        assert speeds[0] == pytest.approx(abs(_speed(cal, env.gear, clutch)))
        assert speeds[-1] == pytest.approx(abs(_speed(cal, env.gear, en.rated_rpm)))
        hssm = 0.6 * cal.max_curvature_theoretical(env.gear) / cal.slip_ratio
        points = env.grid() + env.between() + env.beyond_speed(vehicle, cal)
        for p in points:
            assert p.k_req * p.speed_m_s**2 <= lateral * (1 + 1e-9)
            assert p.k_req <= min(hssm, K_MAX_LAW) * (1 + 1e-9)
            assert (p.speed_m_s < 0) == (env.gear == "R")
        # every speed row has turns to fit, down to the map's smallest curvature
        assert {i for i, _ in env.cells()} == set(range(len(speeds)))
        assert all((i, j - 1) in env.cells() for i, j in env.cells() if j > 0)  # no holes
        for (i, j), p in env.edges():
            assert not env.inside(env.speeds_m_s[i], ks[j])  # the corner it fixes lies beyond
            assert env.inside(p.speed_m_s, p.k_req) and ks[j - 1] < p.k_req <= ks[j]


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=15, deadline=None)
def test_the_map_gives_each_fitted_point_its_correction(seed: int) -> None:
    """Corrections at the fit's points shaped as fitted ones are (falling from ~1.35 with the
    lateral acceleration, here with a +-0.03 ripple so that no two points agree) make a valid
    map that returns each of them at its point: at the grid's nodes, and at the boundary
    points whose edge cell was solved for them. (A pattern with no relation to the lateral
    acceleration can ask an edge corner for less than the range's 0.2: it is then clipped.)"""
    vehicle = random_vehicle(seed)
    cal = calibration_from_vehicle(vehicle)
    envelopes = envelope(vehicle, cal, K_MAX_LAW)
    points = [p for env in envelopes for p in env.grid()]
    lateral = 0.6 * vehicle.soil.mu_y_max * GRAVITY_M_S2
    wanted = [
        1.35 - 0.35 * p.k_req * p.speed_m_s**2 / lateral + 0.03 * math.sin(7.0 * n)
        for n, p in enumerate(points)
    ]
    mapped = _slip_map(cal, envelopes, wanted)
    for p, c in zip(points, wanted, strict=True):
        # at the point as the file writes its axes (6 digits): a node read a hair off it
        # would mix in its neighbour; an edge's solve divides the file's rounding by its
        # weight (>= 1/8), and this pattern puts edge corners far from the rest: 1e-4
        v, k = (float(f"{x:.6g}") for x in (p.speed_m_s, p.k_req))
        assert mapped.slip_factor(p.gear, v, k) == pytest.approx(c, rel=1e-4)
