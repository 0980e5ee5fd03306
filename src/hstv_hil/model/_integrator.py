"""numba integrator of the plant: one 10 ms tick in error-controlled Rosenbrock sub-steps.

The exchange with the controller is a fixed tick (inputs held over it). Inside the tick the
state is advanced by ROS2 (Verwer, Spee, Blom, Hundsdorfer 1999: two-stage, L-stable,
linearly implicit, second order for *any* Jacobian approximation, i.e. a W-method) in
sub-steps chosen by its embedded first-order (linearly implicit Euler) error estimate:

    W = I - gamma h J,   W k1 = f(x),   W k2 = f(x + h k1) - 2 k1
    x+ = x + h (1.5 k1 + 0.5 k2),       err = h |0.5 (k1 + k2)| / (atol + rtol |x|)

Because ROS2 keeps its order with an inexact Jacobian, J (central differences of the nine
dynamic states, symmetric under the left/right mirror) is reused over ticks up to an age,
and retaken when a shift changes the gear ratio, when a sub-step with an old J is rejected,
and where a valve opening or closing changes the stiffness (event detection, ``advance``).
Cost is bounded: at most ``MAX_ATTEMPTS`` sub-step attempts a tick, after which the rest of
the tick is taken in one step and the tick is flagged. Everything is deterministic (no
clocks, no randomness): same inputs and memory, same outputs, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hstv_hil.model._kernels import (
    STATE_SCALE,
    rhs,
    switch_openings,
    switch_time_constant,
    unpack,
    work_size,
)
from hstv_hil.model.state import (
    N_DYN,
    N_INPUT,
    N_MEM,
    N_STATE,
    N_STATS,
    N_SWITCHES,
    C,
    M,
    S,
    T,
    U,
)

ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: How much of each state's own size its tolerance allows (rtol x this x |x|): none for the
#: body velocities, whose errors are judged against how much they vary, not how large they are
#: (30 km/h with a 0.1 m/s speed change); full for the rest.
REL_WEIGHT = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
FD_REL_STEP = 1e-6  # central differences: truncation ~ step^2, rounding ~ eps / step
GROW_MAX = 4.0
SHRINK_MIN = 0.2
SAFETY = 0.9
#: Rows of the vector workspace.
F0, K1, K2, XT, FT, XC, FM, UL, SW, WK = range(10)
N_VEC_ROWS = 10


def make_workspace(n_wheels_per_side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scratch arrays of :func:`advance`: (matrices, vectors, pivots)."""
    mats = np.zeros((2, N_STATE, N_STATE))
    vecs = np.zeros(
        (N_VEC_ROWS, max(N_STATE, N_INPUT, 2 * N_SWITCHES, work_size(n_wheels_per_side)))
    )
    piv = np.zeros(N_STATE, dtype=np.int64)
    return mats, vecs, piv


def new_memory() -> np.ndarray:
    mem = np.zeros(N_MEM)
    mem[M.ENGINE_ON] = 1.0
    return mem


@njit(cache=True, nogil=True)
def _lu_factor(a, piv):  # type: ignore[no-untyped-def]
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]


@njit(cache=True, nogil=True)
def _lu_solve(a, piv, b):  # type: ignore[no-untyped-def]
    n = a.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]


@njit(cache=True, nogil=True)
def jacobian(x, u, kp, jac, xt, fp, fm, wk):  # type: ignore[no-untyped-def]
    """Central-difference Jacobian (2 N_DYN evaluations). Probing both sides of every state
    makes it mirror-symmetric at the abs()/sign kinks of signed states, where a one-sided
    difference sees only one slope. The position columns are zero (no feedback)."""
    no_aux = wk[:0]
    for i in range(N_STATE):
        xt[i] = x[i]
        for j in range(N_STATE):
            jac[i, j] = 0.0
    for j in range(N_DYN):
        d = FD_REL_STEP * max(abs(x[j]), STATE_SCALE[j])
        xt[j] = x[j] + d
        rhs(xt, u, kp, fp, no_aux, wk)
        xt[j] = x[j] - d
        rhs(xt, u, kp, fm, no_aux, wk)
        xt[j] = x[j]
        inv = 0.5 / d
        for i in range(N_STATE):
            jac[i, j] = (fp[i] - fm[i]) * inv


@njit(cache=True, nogil=True)
def _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem):  # type: ignore[no-untyped-def]
    jacobian(xc, u, kp, jac, xt, ft, fm, wk)
    switch_openings(xc, u, kp, sw)
    for j in range(N_SWITCHES):
        mem[M.JAC_SWITCHES + j] = sw[j]
    mem[M.JAC_VALID] = 1.0
    mem[M.JAC_AGE] = 0.0
    mem[M.JAC_GEAR] = u[U.GEAR_RATIO]


@njit(cache=True, nogil=True)
def _switched(kp, sw, ref, ref_offset, h):  # type: ignore[no-untyped-def]
    """Index of the first switching element whose opening differs from ref[ref_offset:] by
    enough to matter over a step h (its stiffness changes by more than 1/h), or -1."""
    for j in range(N_SWITCHES):
        if abs(sw[j] - ref[ref_offset + j]) * h > switch_time_constant(kp, j):
            return j
    return -1


@njit(cache=True, nogil=True)
def advance(x, u_in, kp, dt, x_out, aux, mats, vecs, piv, mem, cfg, stats):  # type: ignore[no-untyped-def]
    """Advance x over one tick of length dt with the inputs u_in held; x_out the result,
    aux the auxiliaries at x_out; mem the integrator's memory, cfg its settings, stats this
    tick's statistics (all indexed by state.M / C / T).

    Event detection: a valve opening or closing (``_kernels.switch_openings``) changes the
    Jacobian abruptly, and a linearly implicit step with the other side's stiffness is wrong
    in a way its own error estimate cannot see. A sub-step that starts where the Jacobian's
    stiffness is off by more than 1/h retakes it; a sub-step that crosses a switch is cut until
    it is no longer than twice the element's time constant."""
    jac = mats[0]
    w = mats[1]
    f0 = vecs[F0, :N_STATE]
    k1 = vecs[K1, :N_STATE]
    k2 = vecs[K2, :N_STATE]
    xt = vecs[XT, :N_STATE]
    ft = vecs[FT, :N_STATE]
    xc = vecs[XC, :N_STATE]
    fm = vecs[FM, :N_STATE]
    u = vecs[UL, :N_INPUT]
    sw = vecs[SW, :N_SWITCHES]
    sw_c = vecs[SW, N_SWITCHES : 2 * N_SWITCHES]
    wk = vecs[WK]
    no_aux = wk[:0]
    for i in range(N_INPUT):
        u[i] = u_in[i]
    replay = cfg[C.REPLAY_ENGINE] > 0.5
    if replay:
        mem[M.ENGINE_ON] = u_in[U.ENGINE_ON]
    elif u[U.STARTER] > 0.5:
        mem[M.ENGINE_ON] = 1.0
    u[U.ENGINE_ON] = mem[M.ENGINE_ON]
    stats[T.ENGINE_ON] = mem[M.ENGINE_ON]

    rtol = cfg[C.RTOL]
    adaptive = rtol > 0.0
    max_attempts = int(cfg[C.MAX_ATTEMPTS])
    max_jac = int(cfg[C.MAX_JACOBIANS])
    for i in range(N_STATE):
        xc[i] = x[i]
    rhs(xc, u, kp, f0, no_aux, wk)
    evals = 1
    n_jac = 0
    fresh = False
    switch_openings(xc, u, kp, sw_c)
    if (
        not adaptive
        or mem[M.JAC_VALID] < 0.5
        or mem[M.JAC_AGE] >= cfg[C.JAC_MAX_AGE]
        or mem[M.JAC_GEAR] != u[U.GEAR_RATIO]
        or _switched(kp, sw_c, mem, M.JAC_SWITCHES, dt) >= 0
    ):
        _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem)
        evals += 2 * N_DYN
        n_jac = 1
        fresh = True

    h = (mem[M.H_NEXT] if mem[M.H_NEXT] > 0.0 else dt) if adaptive else dt / cfg[C.FIXED_SUBSTEPS]
    h_next = h
    t = 0.0
    attempts = 0
    accepted = 0
    rejected = 0
    cap_hit = 0
    h_factored = -1.0
    fac = 1.0
    hs = h
    while True:
        rem = dt - t
        if attempts == max_attempts - 1:  # the cap: the rest of the tick in this attempt
            h = rem
            cap_hit = 1
        last = h >= rem * (1.0 - 1e-9)
        hs = rem if last else (0.5 * rem if adaptive and h > 0.5 * rem else h)
        if hs != h_factored:
            g = -ROS2_GAMMA * hs
            for i in range(N_STATE):
                for j in range(N_STATE):
                    w[i, j] = g * jac[i, j]
                w[i, i] += 1.0
            _lu_factor(w, piv)
            h_factored = hs
        for i in range(N_STATE):
            k1[i] = f0[i]
        _lu_solve(w, piv, k1)
        for i in range(N_STATE):
            xt[i] = xc[i] + hs * k1[i]
        rhs(xt, u, kp, ft, no_aux, wk)
        evals += 1
        for i in range(N_STATE):
            k2[i] = ft[i] - 2.0 * k1[i]
        _lu_solve(w, piv, k2)
        for i in range(N_STATE):
            x_out[i] = xc[i] + hs * (1.5 * k1[i] + 0.5 * k2[i])
        attempts += 1
        err = 0.0
        crossing = False
        if adaptive:
            # The embedded estimate, filtered through W^-1 (Shampine): unfiltered it is
            # large on stiff components that the L-stable step damps correctly anyway.
            for i in range(N_STATE):
                ft[i] = 0.5 * hs * (k1[i] + k2[i])
            _lu_solve(w, piv, ft)
            for i in range(N_STATE):
                scale = rtol * (STATE_SCALE[i] + REL_WEIGHT[i] * max(abs(xc[i]), abs(x_out[i])))
                e = abs(ft[i]) / scale
                if not e <= err:  # also catches NaN
                    err = e
            switch_openings(x_out, u, kp, sw)
            j = _switched(kp, sw, sw_c, 0, hs)
            if j >= 0 and cap_hit == 0:
                tau2 = 2.0 * switch_time_constant(kp, j)
                crossing = hs > tau2 * 1.000001
        ok = not adaptive or cap_hit == 1 or (err <= 1.0 and not crossing)
        fac = SAFETY / math.sqrt(max(err, 1e-12)) if adaptive else 1.0
        if not math.isfinite(fac):
            fac = SHRINK_MIN
        if ok:
            accepted += 1
            for i in range(N_STATE):
                xc[i] = x_out[i]
            if last:
                break
            t += hs
            rhs(xc, u, kp, f0, no_aux, wk)
            evals += 1
            fresh = False
            if adaptive:
                h = hs * min(GROW_MAX, max(SHRINK_MIN, fac))
                h_next = h
                switch_openings(xc, u, kp, sw_c)
                moved = _switched(kp, sw_c, mem, M.JAC_SWITCHES, h) >= 0
                if moved and n_jac < max_jac:
                    _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem)
                    evals += 2 * N_DYN
                    n_jac += 1
                    fresh = True
                    h_factored = -1.0
        else:
            rejected += 1
            h = max(tau2, 0.3 * hs) if crossing else hs * max(SHRINK_MIN, min(1.0, fac))
            if not fresh and n_jac < max_jac:  # an old J may be the cause
                _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem)
                evals += 2 * N_DYN
                n_jac += 1
                fresh = True
                h_factored = -1.0
    if adaptive:
        if not cap_hit:
            h_next = max(h_next, hs * min(GROW_MAX, max(SHRINK_MIN, fac)))
        mem[M.H_NEXT] = min(h_next, dt)
    mem[M.JAC_AGE] += 1.0

    stalled = 0
    if (
        not replay
        and u[U.STARTER] <= 0.5
        and mem[M.ENGINE_ON] > 0.5
        and x_out[S.W_ICE] < kp.w_stall
    ):
        mem[M.ENGINE_ON] = 0.0
        stalled = 1
    u[U.ENGINE_ON] = mem[M.ENGINE_ON]
    rhs(x_out, u, kp, ft, aux, wk)
    evals += 1
    stats[T.RHS_EVALS] = evals
    stats[T.SUBSTEPS] = accepted
    stats[T.REJECTED] = rejected
    stats[T.JACOBIANS] = n_jac
    stats[T.CAP_HIT] = cap_hit
    stats[T.STALLED] = stalled


@njit(cache=True, nogil=True)
def tick(x, u, pv, dt, x_out, aux, mats, vecs, piv, mem, cfg, stats):  # type: ignore[no-untyped-def]
    """:func:`advance` with packed parameters (what ``Plant`` calls every tick)."""
    advance(x, u, unpack(pv), dt, x_out, aux, mats, vecs, piv, mem, cfg, stats)


@njit(cache=True, nogil=True)
def simulate(x0, inputs, pv, dt, cfg, states, auxs, stats, mats, vecs, piv, mem):  # type: ignore[no-untyped-def]
    """Run len(inputs) ticks from x0 (pv: packed parameters, mem: the integrator's memory).
    Row k of states is the state at t = k dt; auxs[0] is evaluated with inputs[0], auxs[k]
    (k >= 1) at the end of tick k - 1 with its inputs; stats has one row per tick."""
    kp = unpack(pv)
    n = inputs.shape[0]
    for i in range(N_STATE):
        states[0, i] = x0[i]
    u0 = vecs[UL, :N_INPUT]
    for i in range(N_INPUT):
        u0[i] = inputs[0, i]
    if cfg[C.REPLAY_ENGINE] <= 0.5:
        u0[U.ENGINE_ON] = mem[M.ENGINE_ON]
    rhs(states[0], u0, kp, vecs[FT, :N_STATE], auxs[0], vecs[WK])
    for k in range(n):
        advance(
            states[k],
            inputs[k],
            kp,
            dt,
            states[k + 1],
            auxs[k + 1],
            mats,
            vecs,
            piv,
            mem,
            cfg,
            stats[k],
        )


@njit(cache=True, nogil=True)
def jacobian_alloc(x, u, pv):  # type: ignore[no-untyped-def]
    """Jacobian into a new array: for the scipy reference."""
    kp = unpack(pv)
    jac = np.empty((N_STATE, N_STATE))
    wk = np.empty(work_size(kp.wheel_x.shape[0]))
    jacobian(x, u, kp, jac, np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), wk)
    return jac


__all__ = ["N_STATS", "jacobian_alloc", "make_workspace", "new_memory", "simulate", "tick"]
