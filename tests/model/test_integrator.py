"""The plant's integrator (model/_integrator.py) through its batch entry: the table of
switching elements, event handling across a switch, the tick's check and the cap."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hstv_hil.model import _kernels
from hstv_hil.model.params import load_vehicle, to_kernel
from hstv_hil.model.plant import REAL_TIME, InitialState, initial_state_vector, simulate
from hstv_hil.model.reference import reference_states
from hstv_hil.model.state import N_INPUT, N_SWITCHES, S, T, U, W

KINKS = {W.GOVERNOR, W.ACTUATOR_RATE, W.WHEEL_LIFT}


@pytest.mark.parametrize("name", ["hstv-18t", "hstv-32t"])
def test_every_switching_element_has_an_opening_and_a_time_constant(name: str) -> None:
    kp = to_kernel(load_vehicle(name))
    rng = np.random.default_rng(1)
    taus = np.empty(N_SWITCHES)
    out = np.empty(N_SWITCHES)
    for _ in range(200):
        x = initial_state_vector(load_vehicle(name), InitialState(speed_m_s=rng.uniform(0, 15)))
        x[S.P_PR], x[S.P_RET] = rng.uniform(0.0, 50e6, 2)
        x[S.W_ICE] = rng.uniform(-5.0, 290.0)
        x[S.E_P] = rng.uniform(-1, 1)
        u = np.zeros(N_INPUT)
        u[[U.ACCEL, U.BRAKE, U.GB_BRAKE]] = rng.uniform(0, 1, 3)
        u[U.PUMP_H] = rng.uniform(-1, 1)
        u[U.GEAR_RATIO] = rng.choice([0.0, 4.8, 1.18, -4.8])
        u[U.ENGINE_ON] = rng.integers(0, 2)
        _kernels.switch_openings(x, u, kp, out)
        _kernels.switch_time_constants(kp, u, taus)
        assert np.all((out >= 0.0) & (out <= 1.0)), out
        for w in W:  # stiff elements have a time constant, kinks are crossed (0)
            assert (taus[w] == 0.0) if w in KINKS else (0.0 < taus[w] < 10.0), (w, taus[w])


def _run(inputs: np.ndarray, x0: np.ndarray, vehicle: str = "hstv-18t", **settings: int):  # type: ignore[no-untyped-def]
    integ = dataclasses.replace(REAL_TIME, **settings)
    return simulate(load_vehicle(vehicle), x0, inputs, integrator=integ, replay_engine=True)


def _clutch_dump() -> tuple[np.ndarray, np.ndarray]:
    """At rest in N at full pedal for 0.3 s, then 1st gear: the launch clutch closes at once."""
    v = load_vehicle("hstv-18t")
    x0 = initial_state_vector(v, InitialState())
    u = np.zeros((60, N_INPUT))
    u[:, U.ACCEL] = 1.0
    u[:, U.ENGINE_ON] = 1.0
    u[30:, U.GEAR_RATIO] = v.gear_ratio("1")
    return u, x0


def test_a_gear_step_restarts_the_tick_and_the_switch_is_checked() -> None:
    u, x0 = _clutch_dump()
    st = _run(u, x0).stats
    k = 30
    assert st[k, T.JACOBIANS] >= 1 and st[k, T.SUBSTEPS] >= 5  # restarted short, fresh J
    assert st[k:, T.CHECK_PASSES].max() >= 1  # the contact leaving rest is a checked switch
    assert st[:, T.CAP_HIT].sum() == 0


def test_where_the_plant_leaves_the_reference_the_tick_says_so() -> None:
    """Braking to rest in 2nd with the pump held (open loop): a relief valve opens, the clutch
    breaks out of stick, the tracks stop. Against Radau the run meets stage 1's targets (1 %
    motion, 2 % pressure), and where any error first passed 1 % of a signal's range the
    integrator would have flagged that tick or one of the five before it (its check failed or
    the cap hit): the plant does not go wrong silently."""
    v = load_vehicle("hstv-18t")
    x0 = initial_state_vector(v, InitialState(speed_m_s=7.0, gear="2"))
    n = 300
    u = np.zeros((n, N_INPUT))
    u[:, U.GEAR_RATIO] = v.gear_ratio("2")
    u[:, U.ENGINE_ON] = 1.0
    u[:, U.PUMP_H] = 0.4
    u[:100, U.ACCEL] = 0.5
    u[100:, U.BRAKE] = np.clip(np.arange(n - 100) / 30.0, 0.0, 1.0)
    ref = reference_states(v, x0, u, 0.01)
    run = _run(u, x0)
    for s in (S.P_PR, S.P_RET, S.VX, S.WZ):
        scale = max(np.ptp(ref[:, s]), 1e6 if s in (S.P_PR, S.P_RET) else 0.05)
        err = np.abs((run.states[:, s] - ref[:, s]) / scale)
        assert err.max() <= (0.02 if s in (S.P_PR, S.P_RET) else 0.01), (s, err.max())
        flagged = (run.stats[:, T.CHECK_FAILED] + run.stats[:, T.CAP_HIT]) > 0
        over = np.flatnonzero(err > 0.01)
        if over.size:  # state k is the end of tick k - 1
            k = int(over[0]) - 1
            assert flagged[max(0, k - 5) : k + 1].any(), (s, k)


def test_the_cap_forces_the_tick_through_and_says_so() -> None:
    u, x0 = _clutch_dump()
    st = _run(u, x0, max_attempts=3).stats
    assert st[30, T.CAP_HIT] == 1
    assert np.isfinite(st[:, T.RHS_EVALS]).all()


@pytest.mark.parametrize(("drive", "vehicle"), [(17, 17), (140, 0), (13, 13), (192, 12), (37, 17)])
def test_generated_drives_that_hit_the_cap_no_longer_do(drive: int, vehicle: int) -> None:
    """Random drives on random vehicles (`verify stage1 --random 200 --random-vehicles 20`,
    seed 0) that hit the sub-step cap before the motor's losses at rest, each track's own
    contact row, the contact's saturation and the leakage's flow share were in the table:
    a gear engaged at rest at full pedal with one track spinning up first (17, 140), a
    clutch locking up while reversing (13), a braked stop at full pedal (192), a clutch
    locking up at speed, each retry of the sub-step across it only 0.1 % shorter (37)."""
    from hstv_hil.closedloop import controller_on, run_any
    from hstv_hil.control.controller import Controller
    from hstv_hil.verify.stage1 import RandomCase

    v, scenario = RandomCase(drive, vehicle, None, "paper", 15.0).build()
    config, cal = controller_on(v, "paper")
    stats = run_any(v, scenario, Controller(config, cal)).stats
    assert stats[:, T.CAP_HIT].sum() == 0
    assert stats[:, T.RHS_EVALS].max() <= 400
