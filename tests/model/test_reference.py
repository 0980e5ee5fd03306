"""The real-time integrator against a tight Radau reference, on the same tick inputs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import offline, simulate
from hstv_hil.model.reference import reference_states
from hstv_hil.model.state import S
from hstv_hil.verify.stage1 import motion_error, normalised_error
from tests.conftest import run


def test_reference_is_converged(vehicle: VehicleParams) -> None:
    """Radau at rtol 1e-8 and 1e-10 agree far below every error the plant is judged by."""
    driven = run(vehicle, "pivot-breakaway")
    inputs = driven.inputs[:300]
    ref8 = reference_states(vehicle, driven.states[0], inputs, 0.01, rtol=1e-8)
    ref10 = reference_states(vehicle, driven.states[0], inputs, 0.01, rtol=1e-10)
    assert motion_error(ref8, ref10) < 1e-6
    assert normalised_error(ref8[:, S.P_PR], ref10[:, S.P_PR], 1e6) < 1e-6


@pytest.mark.parametrize("scenario", ["step-steer", "bang-bang-steer"])
def test_error_falls_along_the_tolerance_ladder(vehicle: VehicleParams, scenario: str) -> None:
    """Convergence: each tenfold tighter tolerance gives a smaller error against Radau (the
    swashplate at its rate limit, the lines into the relief valves and across each other)."""
    driven = run(vehicle, scenario)
    ref = reference_states(vehicle, driven.states[0], driven.inputs, 0.01)
    errors = [
        motion_error(
            simulate(
                vehicle, driven.states[0], driven.inputs, integrator=offline(r), replay_engine=True
            ).states,
            ref,
        )
        for r in (1e-2, 1e-3, 1e-4, 1e-5)
    ]
    assert all(b < a for a, b in itertools.pairwise(errors)), errors
    assert errors[1] < 0.01  # the real-time tolerance meets the 1 % target
    np.testing.assert_array_equal(driven.states[0], ref[0])
