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
    switch_time_constants,
    unpack,
    work_size,
)
from hstv_hil.model.state import (
    M_U_PREV,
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
#: A stiff element switched where its stiffness changed by more than this / h: a step whose
#: J is off by half of 1 / h already misleads its error estimate (the make-up valve closing
#: under a J taken while it was open: 32 t clutch dump, p 2.6 % at 1, 1.1 % at 0.5 and 0.2).
SWITCH_SENSITIVITY = 0.5
#: ... or where it changed by more than this share of itself, however short the step: else
#: tiny sub-steps under a stale J (a gear engaged at rest: the contact's stiffness falls
#: 10x as the tracks start) never see a change worth a new J, and stay tiny.
RELATIVE_CHANGE = 0.5
#: A tick is checked where a stiff element's stiffness changed by more than this / dt over
#: it (a J retake needs a change of 1 / h): a tenth-tick-sized change of a valve's
#: stiffness already lets the sub-steps' estimate miss what the old J does to the lines.
CHECK_SENSITIVITY = 0.2
#: The tick's check accepts two passes this many tolerance units apart (the sub-steps keep
#: each to one; over a tick's several sub-steps their errors add up to a few).
CHECK_TOLERANCE = 3.0
#: A kink (no stiffness of its own) counts as crossed when its opening moved by this.
KINK_CHANGE = 0.25
#: Each check pass of a switching tick: this much finer a tolerance, a first sub-step
#: sqrt(this) shorter (second order: the step goes with the square root of the tolerance).
CHECK_FACTOR = 4.0
CHECK_STEP_FACTOR = math.sqrt(CHECK_FACTOR)
#: Inputs that act on a stiff element directly, so that a step in one starts a transient
#: there: a change retakes J and restarts the sub-steps short. The pump command and the
#: pedal act through lags (swashplate, governor) and non-stiff shafts, so they do not.
STEP_INPUTS = (int(U.GEAR_RATIO), int(U.BRAKE), int(U.GB_BRAKE), int(U.STARTER), int(U.ENGINE_ON))
#: After an input step, the first sub-step: this share of the stiffest open element's time constant.
RESTART_FRACTION = 0.5
#: A sub-step rejected for crossing a switch is at least this much shorter on its retry.
CROSSING_CUT = 0.9
#: Rows of the vector workspace.
F0, K1, K2, XT, FT, XC, FM, UL, SW, WK, X1, TAU, BUD = range(13)
N_VEC_ROWS = 13
#: Slots of the tick's budget row: what is left to spend and what was spent.
B_ATTEMPTS, B_MAX_ATTEMPTS, B_JAC, B_MAX_JAC, B_EVALS, B_SUBSTEPS, B_REJECTED, B_MAX_AGE = range(8)
N_BUDGET = 8


def make_workspace(n_wheels_per_side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scratch arrays of :func:`advance`: (matrices, vectors, pivots)."""
    mats = np.zeros((2, N_STATE, N_STATE))
    vecs = np.zeros(
        (N_VEC_ROWS, max(N_STATE, N_INPUT, 3 * N_SWITCHES, N_BUDGET, work_size(n_wheels_per_side)))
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


@njit(cache=True, nogil=True)
def _switched(taus, sw, ref, ref_offset, h, dt):  # type: ignore[no-untyped-def]
    """The shortest sub-step that crosses the elements that switched between the openings
    ref[ref_offset:] and sw over a step h (inf: none switched, 0: only kinks did). A stiff
    element switched when its stiffness changed by more than SWITCH_SENSITIVITY / h, or by
    more than RELATIVE_CHANGE of itself while it is stiff at the scale of the tick dt; it is crossed
    accurately in sub-steps of twice its time constant at the stiffer end. A kink (time
    constant 0) switched when the state went to its other side. Every row is looked at, so
    the result does not depend on the table's order (the mirror image gives the same)."""
    limit = math.inf
    for j in range(N_SWITCHES):
        a = sw[j]
        b = ref[ref_offset + j]
        d = abs(a - b)
        if taus[j] > 0.0:
            big = max(a, b)
            relative = d > RELATIVE_CHANGE * big and big * dt > taus[j]
            if d * h > SWITCH_SENSITIVITY * taus[j] or relative:
                limit = min(limit, 2.0 * taus[j] / max(big, 1e-3))
        elif d > KINK_CHANGE:
            limit = min(limit, 0.0)
    return limit


@njit(cache=True, nogil=True)
def _tick_error(a, b, rtol):  # type: ignore[no-untyped-def]
    """max_i |a_i - b_i| / tolerance_i, the sub-steps' own tolerance on the tick's end."""
    err = 0.0
    for i in range(N_STATE):
        scale = rtol * (STATE_SCALE[i] + REL_WEIGHT[i] * max(abs(a[i]), abs(b[i])))
        e = abs(a[i] - b[i]) / scale
        if not e <= err:
            err = e
    return err


@njit(cache=True, nogil=True)
def _pass(x, u, kp, dt, rtol, h0, x_out, mats, vecs, piv, mem, taus, budget):  # type: ignore[no-untyped-def]
    """One integration of the tick from x at tolerance rtol (<= 0: FIXED_SUBSTEPS equal steps)
    starting with sub-step h0; budget (slots B_*) holds what may be spent and is charged.
    Returns (h proposed next, cap hit, the largest opening change of any element over the
    accepted sub-steps in units of what matters to it (>= 1: it switched), starved: a
    Jacobian was due and the budget had none left)."""
    jac = mats[0]
    w = mats[1]
    f0 = vecs[F0, :N_STATE]
    k1 = vecs[K1, :N_STATE]
    k2 = vecs[K2, :N_STATE]
    xt = vecs[XT, :N_STATE]
    ft = vecs[FT, :N_STATE]
    xc = vecs[XC, :N_STATE]
    fm = vecs[FM, :N_STATE]
    sw = vecs[SW, :N_SWITCHES]
    sw_c = vecs[SW, N_SWITCHES : 2 * N_SWITCHES]
    sw_0 = vecs[SW, 2 * N_SWITCHES : 3 * N_SWITCHES]
    wk = vecs[WK]
    no_aux = wk[:0]
    adaptive = rtol > 0.0
    for i in range(N_STATE):
        xc[i] = x[i]
    rhs(xc, u, kp, f0, no_aux, wk)
    budget[B_EVALS] += 1
    fresh = False
    switch_openings(xc, u, kp, sw_c)
    for j in range(N_SWITCHES):
        sw_0[j] = sw_c[j]
    if (
        not adaptive
        or mem[M.JAC_VALID] < 0.5
        or mem[M.JAC_AGE] >= budget[B_MAX_AGE]
        or _switched(taus, sw_c, mem, M.JAC_SWITCHES, dt, dt) < math.inf
    ):
        _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem)
        budget[B_EVALS] += 2 * N_DYN
        budget[B_JAC] += 1
        fresh = True

    h = h0
    h_next = h
    t = 0.0
    cap_hit = 0
    h_factored = -1.0
    fac = 1.0
    hs = h
    tau2 = 0.0
    moved_max = 0.0
    h_accepted = math.inf  # before the first acceptance any rejection may be J's
    starved = False  # a Jacobian was due and none was left: this pass is not to be trusted
    while True:
        rem = dt - t
        if budget[B_ATTEMPTS] >= budget[B_MAX_ATTEMPTS] - 1:  # the cap: the rest in one step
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
        budget[B_EVALS] += 1
        for i in range(N_STATE):
            k2[i] = ft[i] - 2.0 * k1[i]
        _lu_solve(w, piv, k2)
        for i in range(N_STATE):
            x_out[i] = xc[i] + hs * (1.5 * k1[i] + 0.5 * k2[i])
        budget[B_ATTEMPTS] += 1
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
            tau2 = _switched(taus, sw, sw_c, 0, hs, dt)
            crossing = cap_hit == 0 and tau2 > 0.0 and hs > tau2 * 1.000001
        ok = not adaptive or cap_hit == 1 or (err <= 1.0 and not crossing)
        fac = SAFETY / math.sqrt(max(err, 1e-12)) if adaptive else 1.0
        if not math.isfinite(fac):
            fac = SHRINK_MIN
        if ok:
            budget[B_SUBSTEPS] += 1
            h_accepted = hs
            for i in range(N_STATE):
                xc[i] = x_out[i]
            if adaptive:
                for j in range(N_SWITCHES):
                    d = abs(sw[j] - sw_0[j])
                    d = d * dt / (CHECK_SENSITIVITY * taus[j]) if taus[j] > 0.0 else d / KINK_CHANGE
                    moved_max = max(moved_max, d)
            if last:
                break
            t += hs
            rhs(xc, u, kp, f0, no_aux, wk)
            budget[B_EVALS] += 1
            fresh = False
            if adaptive:
                h = hs * min(GROW_MAX, max(SHRINK_MIN, fac))
                h_next = h
                for j in range(N_SWITCHES):
                    sw_c[j] = sw[j]
                moved = _switched(taus, sw_c, mem, M.JAC_SWITCHES, h, dt) < math.inf
                starved = starved or (moved and budget[B_JAC] >= budget[B_MAX_JAC])
                if moved and budget[B_JAC] < budget[B_MAX_JAC]:
                    _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem)
                    budget[B_EVALS] += 2 * N_DYN
                    budget[B_JAC] += 1
                    fresh = True
                    h_factored = -1.0
        else:
            budget[B_REJECTED] += 1
            h = hs * max(SHRINK_MIN, min(1.0, fac))
            if crossing:
                # cut to the crossing's resolution, at least by a tenth: tau2 comes from the
                # rejected step's end and barely moves with the step, so h = tau2 alone crept
                # down 0.1 % a try (a clutch locking up: 90 rejections, the cap)
                h = min(h, max(tau2, 0.3 * hs), CROSSING_CUT * hs)
            # a step that grew past the last accepted one failed by its length; one that did
            # not, by its J (retaking J on every rejection spent the budget on growth: a
            # clutch locking up later in the tick then found none left)
            suspect = not fresh and hs <= h_accepted * (1.0 + 1e-9)
            starved = starved or (suspect and budget[B_JAC] >= budget[B_MAX_JAC])
            if suspect and budget[B_JAC] < budget[B_MAX_JAC]:
                _take_jacobian(xc, u, kp, jac, xt, ft, fm, wk, sw, mem)
                budget[B_EVALS] += 2 * N_DYN
                budget[B_JAC] += 1
                fresh = True
                h_factored = -1.0
    if adaptive and not cap_hit:
        h_next = max(h_next, hs * min(GROW_MAX, max(SHRINK_MIN, fac)))
    return min(h_next, dt), cap_hit, moved_max, starved


@njit(cache=True, nogil=True)
def advance(x, u_in, kp, dt, x_out, aux, mats, vecs, piv, mem, cfg, stats):  # type: ignore[no-untyped-def]
    """Advance x over one tick of length dt with the inputs u_in held; x_out the result,
    aux the auxiliaries at x_out; mem the integrator's memory, cfg its settings, stats this
    tick's statistics (all indexed by state.M / C / T).

    Event detection, from the table of switching elements (state.W, ``_kernels``): a stiff
    element opening or closing changes the Jacobian abruptly, and a linearly implicit step
    with the other side's stiffness is wrong in a way its own error estimate cannot see.
    Where an element switched (``_switched``) J is retaken, a sub-step across a stiff
    element's band is cut to twice its time constant at the stiffer end, and a kink crossed
    retakes J after it. A step in one of STEP_INPUTS retakes J and starts the tick short.

    The tick's check: the sub-steps' estimate is local and can be blind across a switch, so
    a tick in which an element switched (CHECK_SENSITIVITY) is integrated again CHECK_FACTOR
    finer with a fresh J (up to CHECK_PASSES times) and the ends compared; the finer end is
    taken, and a tick whose passes differ by more than CHECK_TOLERANCE units, or whose finer
    pass ran out of budget, is flagged (T.CHECK_FAILED). Only the ticks that switch pay."""
    u = vecs[UL, :N_INPUT]
    x_first = vecs[X1, :N_STATE]
    ft = vecs[FT, :N_STATE]
    wk = vecs[WK]
    taus = vecs[TAU, :N_SWITCHES]
    budget = vecs[BUD, :N_BUDGET]
    for i in range(N_INPUT):
        u[i] = u_in[i]
    replay = cfg[C.REPLAY_ENGINE] > 0.5
    if replay:
        mem[M.ENGINE_ON] = u_in[U.ENGINE_ON]
    elif u[U.STARTER] > 0.5:
        mem[M.ENGINE_ON] = 1.0
    u[U.ENGINE_ON] = mem[M.ENGINE_ON]
    stats[T.ENGINE_ON] = mem[M.ENGINE_ON]
    switch_time_constants(kp, u, taus)
    for i in range(N_BUDGET):
        budget[i] = 0.0
    budget[B_MAX_ATTEMPTS] = cfg[C.MAX_ATTEMPTS]
    budget[B_MAX_JAC] = cfg[C.MAX_JACOBIANS]
    budget[B_MAX_AGE] = cfg[C.JAC_MAX_AGE]

    rtol = cfg[C.RTOL]
    adaptive = rtol > 0.0
    h0 = (mem[M.H_NEXT] if mem[M.H_NEXT] > 0.0 else dt) if adaptive else dt / cfg[C.FIXED_SUBSTEPS]
    stepped = False
    for i in STEP_INPUTS:
        stepped = stepped or u[i] != mem[M_U_PREV + i]
    for i in range(N_INPUT):
        mem[M_U_PREV + i] = u[i]
    if stepped:
        mem[M.JAC_VALID] = 0.0
    if adaptive and stepped:
        # An input step starts a fast transient in whatever stiff element is open (a gear
        # engaged at rest: the ground contact, tau ~ 0.1 ms); a first sub-step of half a
        # tick across it gave 2.5x the carrier-speed error of a short restart (measured
        # on the clutch dump's first tick; shorter than 0.5 tau changed nothing more).
        sw = vecs[SW, :N_SWITCHES]
        switch_openings(x, u, kp, sw)
        for j in range(N_SWITCHES):
            if taus[j] > 0.0 and sw[j] > 0.0:
                h0 = min(h0, RESTART_FRACTION * taus[j] / sw[j])
    h_next, cap_hit, moved, _ = _pass(
        x, u, kp, dt, rtol, h0, x_out, mats, vecs, piv, mem, taus, budget
    )
    passes = 0
    check_err = 0.0
    failed = 0
    if adaptive and moved >= 1.0 and cap_hit == 0:
        tol = rtol
        while passes < int(cfg[C.CHECK_PASSES]):
            for i in range(N_STATE):
                x_first[i] = x_out[i]
            tol = tol / CHECK_FACTOR
            mem[M.JAC_VALID] = 0.0  # a fresh Jacobian: the first one may be what was wrong
            h0 = h0 / CHECK_STEP_FACTOR
            _, capped, _, starved = _pass(
                x, u, kp, dt, tol, h0, x_out, mats, vecs, piv, mem, taus, budget
            )
            passes += 1
            if capped or starved:  # out of budget: the finer pass is the worse one, keep the last
                for i in range(N_STATE):
                    x_out[i] = x_first[i]
                failed = 1
                break
            check_err = _tick_error(x_first, x_out, rtol) / CHECK_TOLERANCE
            if check_err <= 1.0:
                break
        failed = 1 if check_err > 1.0 else failed
    if adaptive:
        mem[M.H_NEXT] = h_next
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
    stats[T.RHS_EVALS] = budget[B_EVALS] + 1
    stats[T.SUBSTEPS] = budget[B_SUBSTEPS]
    stats[T.REJECTED] = budget[B_REJECTED]
    stats[T.JACOBIANS] = budget[B_JAC]
    stats[T.CAP_HIT] = cap_hit
    stats[T.STALLED] = stalled
    stats[T.CHECK_PASSES] = passes
    stats[T.CHECK_ERR] = check_err
    stats[T.CHECK_FAILED] = failed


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
