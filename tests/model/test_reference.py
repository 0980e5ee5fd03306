from __future__ import annotations

import numpy as np

from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import initial_state_vector
from hstv_hil.model.reference import reference_states
from hstv_hil.model.state import S
from hstv_hil.scenarios.timetable import load_scenario
from tests.conftest import run


def test_fixed_step_converges_to_reference_on_step_steer(vehicle: VehicleParams) -> None:
    """A step steer is the hardest open-loop case (the swashplate moves at its rate limit):
    measured at dt = 0.01 s, vx 0.02 %, vy 0.9 %, wz 2.7 % peak error in the transient;
    the half step roughly halves it."""
    sc = load_scenario("step-steer")
    ticks = sc.tick_inputs(vehicle)
    ref = reference_states(vehicle, initial_state_vector(vehicle, sc.initial_state()), ticks, 0.01)
    for s in (S.VX, S.VY, S.WZ):
        scale = np.abs(ref[:, s]).max()
        err_10 = np.abs(run(vehicle, sc, 0.01).states[:, s] - ref[:, s]).max() / scale
        err_5 = np.abs(run(vehicle, sc, 0.005).states[::2, s] - ref[:, s]).max() / scale
        assert err_10 < (0.03 if s == S.WZ else 0.01), s
        assert err_5 < err_10 or err_5 < 1e-5, s
