"""The Radau reference itself (the plant against it: tests/verify/test_stage1.py, every
scenario, both vehicles, with the tolerance ladder)."""

from __future__ import annotations

from hstv_hil.model.params import VehicleParams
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
