"""numba kernels of the plant: the derivatives (the integrator is in ``_integrator``).

Pure, allocation-free functions on float64 arrays; ``kp`` is a :class:`KernelParams`.
docs/model.md maps each block below to the paper's equation it implements.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hstv_hil.model.params import KernelParams
from hstv_hil.model.state import N_STATE, A, S, U, W

GRAVITY = 9.80665
#: Typical magnitude of each state: the floor of the Jacobian's difference step and of the
#: error control's absolute tolerance (atol = rtol * this), also the reference's atol.
STATE_SCALE = np.array(
    [0.1, 0.05, 0.01, 10.0, 10.0, 10.0, 1e6, 1e6, 0.01, 1.0, 1.0, 0.1], dtype=np.float64
)


@njit(cache=True)
def work_size(n_wheels_per_side: int) -> int:
    """Length of the scratch array ``wk`` that :func:`rhs` needs."""
    return 4 * 2 * n_wheels_per_side


@njit(cache=True, nogil=True)
def unpack(pv):  # type: ignore[no-untyped-def]
    """The inverse of params.pack (tests/model/test_plant.py checks the round trip)."""
    nw = int(pv[0])
    nc = int(pv[1])
    wheel_x = pv[2 : 2 + nw]
    eng_w = pv[2 + nw : 2 + nw + nc]
    eng_t = pv[2 + nw + nc : 2 + nw + 2 * nc]
    s = pv[2 + nw + 2 * nc :]
    return KernelParams(
        wheel_x,
        eng_w,
        eng_t,
        s[0],
        s[1],
        s[2],
        s[3],
        s[4],
        s[5],
        s[6],
        s[7],
        s[8],
        s[9],
        s[10],
        s[11],
        s[12],
        s[13],
        s[14],
        s[15],
        s[16],
        s[17],
        s[18],
        s[19],
        s[20],
        s[21],
        s[22],
        s[23],
        s[24],
        s[25],
        s[26],
        s[27],
        s[28],
        s[29],
        s[30],
        s[31],
        s[32],
        s[33],
        s[34],
        s[35],
        s[36],
        s[37],
        s[38],
        s[39],
        s[40],
        s[41],
        s[42],
        s[43],
        s[44],
        s[45],
        s[46],
        s[47],
        s[48],
        s[49],
        s[50],
        s[51],
        s[52],
        s[53],
        s[54],
        s[55],
        s[56],
        s[57],
        s[58],
        s[59],
    )


@njit(cache=True, nogil=True)
def _interp(xs, ys, x):  # type: ignore[no-untyped-def]
    """Piecewise-linear table look-up, held constant beyond the ends."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    i = 1
    while xs[i] < x:
        i += 1
    f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + f * (ys[i] - ys[i - 1])


@njit(cache=True, nogil=True)
def _clip(x, lo, hi):  # type: ignore[no-untyped-def]
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True, nogil=True)
def _relu(x):  # type: ignore[no-untyped-def]
    return x if x > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _valve_ramp(x, w):  # type: ignore[no-untyped-def]
    """A valve's opening: 0 below its setting (x <= 0), a quadratic blend over w, then
    x - w/2. Exactly closed below the setting, with a continuous slope (continuous Jacobian)."""
    if x <= 0.0:
        return 0.0
    if x < w:
        return 0.5 * x * x / w
    return x - 0.5 * w


@njit(cache=True, nogil=True)
def drive_wheel_speeds(w_car, w_m, kp):  # type: ignore[no-untyped-def]
    """Willis equations of the two summing planetaries (Eq. 8) + final drives.

    Left (lagging in a left turn) = sun wheel driven backwards by the motor.
    """
    mean = kp.dw_per_car * w_car
    half_diff = kp.dw_per_motor * w_m
    return mean - half_diff, mean + half_diff


@njit(cache=True, nogil=True)
def rhs(x, u, kp, dx, aux, wk):  # type: ignore[no-untyped-def]
    """Time derivatives ``dx`` of state ``x`` under inputs ``u``.

    ``aux`` (length N_AUX, or 0 to skip) receives sensor values, forces and power terms;
    ``wk`` (length work_size) receives per-road-wheel data: friction coefficients cx, cy,
    turning-moment coefficient and vertical load Rz, left wheels first, front to rear.
    """
    vx = x[S.VX]
    vy = x[S.VY]
    wz = x[S.WZ]
    w_e = x[S.W_ICE]
    w_c = x[S.W_CAR]
    w_m = x[S.W_M]
    p_pr = x[S.P_PR]
    p_ret = x[S.P_RET]
    e_p = x[S.E_P]
    theta = x[S.THETA]

    n = kp.wheel_x.shape[0]
    nw = 2 * n
    r = kp.r_dw
    a_k = kp.dw_per_car
    b_k = kp.dw_per_motor
    w_l, w_r = drive_wheel_speeds(w_c, w_m, kp)

    # ---- contacts under every road wheel (Eqs. 6-7), load transfer solved exactly ----
    ev2 = kp.eps_v * kp.eps_v
    mux2 = kp.mu_x * kp.mu_x
    muy2 = kp.mu_y * kp.mu_y
    mu_mean = 0.5 * (kp.mu_x + kp.mu_y)
    r0 = kp.m * GRAVITY / nw
    sum_x2 = 0.0
    for j in range(n):
        sum_x2 += kp.wheel_x[j] * kp.wheel_x[j]
    gx_k = -kp.m * kp.h_cg / (2.0 * sum_x2)
    gy_mag = kp.m * kp.h_cg / (n * 2.0 * kp.half_gauge)
    yaw_sign = math.tanh(wz / kp.eps_wz)
    s_cx_r0 = 0.0
    s_cx_gx = 0.0
    s_cx_gy = 0.0
    s_cy_r0 = 0.0
    s_cy_gx = 0.0
    s_cy_gy = 0.0
    for i in range(nw):
        left = i < n
        y_i = kp.half_gauge if left else -kp.half_gauge
        x_i = kp.wheel_x[i % n]
        vt = (w_l if left else w_r) * r
        vrx = vx - wz * y_i
        vry = vy + wz * x_i
        sx = vrx - vt
        sy = vry
        vr2 = vrx * vrx + vry * vry
        vref = math.sqrt(max(vr2, vt * vt) + ev2)
        vs2 = sx * sx + sy * sy
        slip = math.sqrt(vs2) / vref
        z = slip / kp.s0
        # (1 - exp(-S/S0)) / S, finite at S = 0
        g = (1.0 - 0.5 * z) / kp.s0 if z < 1e-6 else -math.expm1(-z) / slip
        mu_ell = (
            kp.mu_x
            * kp.mu_y
            * math.sqrt((vs2 + ev2) / (mux2 * sy * sy + muy2 * sx * sx + ev2 * 0.5 * (mux2 + muy2)))
        )
        c = mu_ell * g / vref
        cx = -c * sx
        cy = -c * sy
        kb = abs(wz) / math.sqrt(vr2 + ev2) * kp.track_width
        mpc = -0.0375 * mu_mean * kp.sqrt_s_act * kb / (0.925 * kb + 0.15) * yaw_sign
        wk[i] = cx
        wk[nw + i] = cy
        wk[2 * nw + i] = mpc
        gx = gx_k * x_i
        gy = -gy_mag if left else gy_mag
        s_cx_r0 += cx * r0
        s_cx_gx += cx * gx
        s_cx_gy += cx * gy
        s_cy_r0 += cy * r0
        s_cy_gx += cy * gx
        s_cy_gy += cy * gy
    drag = kp.drag_coef * vx * math.sqrt(vx * vx + ev2)
    a11 = kp.m - s_cx_gx
    a12 = -s_cx_gy
    a21 = -s_cy_gx
    a22 = kp.m - s_cy_gy
    b1 = s_cx_r0 - drag
    b2 = s_cy_r0
    det = a11 * a22 - a12 * a21
    ax_est = (b1 * a22 - a12 * b2) / det
    ay_est = (a11 * b2 - a21 * b1) / det

    fx = 0.0
    fy = 0.0
    mz = 0.0
    fx_l = 0.0
    fx_r = 0.0
    rz_l = 0.0
    rz_r = 0.0
    p_slide = 0.0
    p_turn = 0.0
    for i in range(nw):
        left = i < n
        y_i = kp.half_gauge if left else -kp.half_gauge
        x_i = kp.wheel_x[i % n]
        gy = -gy_mag if left else gy_mag
        rz = _relu(r0 + gx_k * x_i * ax_est + gy * ay_est)
        wk[3 * nw + i] = rz
        rx = wk[i] * rz
        ry = wk[nw + i] * rz
        m_pc = wk[2 * nw + i] * rz
        fx += rx
        fy += ry
        mz += x_i * ry - y_i * rx + m_pc
        if left:
            fx_l += rx
            rz_l += rz
        else:
            fx_r += rx
            rz_r += rz
        vt = (w_l if left else w_r) * r
        p_slide += rx * (vx - wz * y_i - vt) + ry * (vy + wz * x_i)
        p_turn += m_pc * wz

    # ---- body (Eq. 5) ----
    dx[S.VX] = (fx - drag) / kp.m + wz * vy
    dx[S.VY] = fy / kp.m - wz * vx
    dx[S.WZ] = mz / kp.jz
    ct = math.cos(theta)
    st = math.sin(theta)
    dx[S.X] = vx * ct - vy * st
    dx[S.Y] = vx * st + vy * ct
    dx[S.THETA] = wz

    # ---- drive wheels: ground reaction, rolling resistance, brakes, final-drive losses ----
    brake = _clip(u[U.BRAKE], 0.0, 1.0)
    sl = math.tanh(w_l / kp.eps_w)
    sr = math.tanh(w_r / kp.eps_w)
    tg_l = -fx_l * r
    tg_r = -fx_r * r
    trr_l = -kp.f_roll * rz_l * r * sl
    trr_r = -kp.f_roll * rz_r * r * sr
    tsb_l = -brake * kp.brake_torque * sl
    tsb_r = -brake * kp.brake_torque * sr
    tfd_l = -(1.0 - kp.eta_fd) * abs(tg_l) * sl
    tfd_r = -(1.0 - kp.eta_fd) * abs(tg_r) * sr
    t_l = tg_l + trr_l + tsb_l + tfd_l
    t_r = tg_r + trr_r + tsb_r + tfd_r

    # ---- engine with all-speed governor ----
    # A stalled engine gets no fuel and coasts down; it is not turned backwards by the pump
    # (compression: a stiff one-way hold below zero speed). The starter cranks it to idle.
    pedal = _clip(u[U.ACCEL], 0.0, 1.0)
    w_set = kp.w_idle + pedal * kp.w_gov_span
    running = u[U.ENGINE_ON] > 0.5
    fuel = _clip((w_set - w_e) / kp.w_droop, 0.0, 1.0) if running else 0.0
    t_fric = (kp.fric0 + kp.fric1 * abs(w_e)) * math.tanh(w_e / kp.eps_w)
    t_eng = fuel * (_interp(kp.eng_w, kp.eng_t, w_e) + t_fric) - t_fric
    if u[U.STARTER] > 0.5:
        t_eng += kp.starter_torque * _clip((kp.w_idle - w_e) / kp.w_droop, 0.0, 1.0)
    elif not running:
        t_eng += kp.c_hold * _valve_ramp(-w_e, kp.eps_w)

    # ---- launch clutch, gearbox, gearbox brake ----
    i_g = u[U.GEAR_RATIO]
    t_cl = 0.0
    slip_cl = 0.0
    if i_g != 0.0:
        slip_cl = w_e - i_g * w_c
        zc = _clip((w_e - kp.w_clutch0) / (kp.w_clutch1 - kp.w_clutch0), 0.0, 1.0)
        t_cl = kp.clutch_cap * zc * zc * (3.0 - 2.0 * zc) * math.tanh(slip_cl / kp.eps_clutch)
    sc = math.tanh(w_c / kp.eps_w)
    t_gb_loss = -(1.0 - kp.eta_gb) * abs(i_g * t_cl) * sc
    t_gbb = -_clip(u[U.GB_BRAKE], 0.0, 1.0) * kp.gb_brake_torque * sc

    # ---- hydrostatic steering mechanism (Eqs. 3, 9-11) ----
    w_p = w_e / kp.i_pto
    dp = p_pr - p_ret
    sp = math.tanh(dp / kp.eps_p)
    q_p = kp.d_p * e_p * w_p
    q_m = kp.d_m * w_m
    q_leak = sp * (kp.nv_p * abs(q_p) + kp.nv_m / (1.0 - kp.nv_m) * abs(q_m)) + kp.c_leak * dp
    # Relief valves (stiff: full pump flow at relief_override_pa above the setting) and
    # make-up check valves from the charge circuit, both closed below their setting and
    # opening over eps_p with a continuous slope; case drain bleeds trapped pressure off.
    q_r1 = kp.k_relief * _valve_ramp(p_pr - kp.p_relief, kp.eps_p)
    q_r2 = kp.k_relief * _valve_ramp(p_ret - kp.p_relief, kp.eps_p)
    q_c1 = kp.k_valve * _valve_ramp(kp.p_charge - p_pr, kp.eps_p)
    q_c2 = kp.k_valve * _valve_ramp(kp.p_charge - p_ret, kp.eps_p)
    q_d1 = kp.c_case * p_pr
    q_d2 = kp.c_case * p_ret
    q_net = (q_p - q_m - q_leak) - (q_r1 - q_r2)  # grouped so that mirroring is exact
    dx[S.P_PR] = kp.e_over_v * (q_net + q_c1 - q_d1)
    dx[S.P_RET] = kp.e_over_v * (-q_net + q_c2 - q_d2)
    # |dp| as dp tanh(dp / eps_p): the losses turn over smoothly where the lines cross, as
    # the leakage does (an abs() kink there defeats the step's error estimate)
    adp = dp * sp
    m_p_loss = kp.nm_p * kp.d_p * abs(e_p) * adp * math.tanh(w_p / kp.eps_w)
    m_p = kp.d_p * e_p * dp + m_p_loss
    m_m_loss = kp.nm_m * kp.d_m * adp * math.tanh(w_m / kp.eps_w)
    m_m = kp.d_m * dp - m_m_loss
    # i_add gear train between motor and sun wheels: eta_add of the motor torque passes
    m_add_loss = (1.0 - kp.eta_add) * abs(m_m) * math.tanh(w_m / kp.eps_w)

    # ---- shafts: engine, carriers, motor (mass matrix diagonal for the symmetric layout) ----
    j_car = kp.j_c + 2.0 * a_k * a_k * kp.j_dw
    j_mot = kp.j_m + 2.0 * b_k * b_k * kp.j_dw
    dx[S.W_ICE] = (t_eng - t_cl - m_p / kp.i_pto) / kp.j_e
    dx[S.W_CAR] = (i_g * t_cl + t_gb_loss + t_gbb + a_k * (t_l + t_r)) / j_car
    dx[S.W_M] = (m_m - m_add_loss + b_k * (t_r - t_l)) / j_mot

    # ---- swashplate actuator: first-order lag, rate-limited ----
    h = _clip(u[U.PUMP_H], -1.0, 1.0)
    dx[S.E_P] = _clip((h - e_p) / kp.act_tau, -kp.act_rate, kp.act_rate)

    if aux.shape[0] > 0:
        aux[A.W_DW_L] = w_l
        aux[A.W_DW_R] = w_r
        aux[A.AX] = (fx - drag) / kp.m
        aux[A.AY] = fy / kp.m
        aux[A.FX_SUM] = fx
        aux[A.FY_SUM] = fy
        aux[A.MZ_CONTACT] = mz
        aux[A.FX_LEFT] = fx_l
        aux[A.FX_RIGHT] = fx_r
        aux[A.RZ_LEFT] = rz_l
        aux[A.RZ_RIGHT] = rz_r
        aux[A.T_ENGINE] = t_eng
        aux[A.T_CLUTCH] = t_cl
        aux[A.T_PUMP] = m_p
        aux[A.T_MOTOR] = m_m
        aux[A.DRAG] = drag
        aux[A.P_ENGINE] = t_eng * w_e
        aux[A.P_DISSIPATED] = (
            -p_slide
            - p_turn
            + drag * vx
            - (trr_l + tsb_l + tfd_l) * w_l
            - (trr_r + tsb_r + tfd_r) * w_r
            + t_cl * slip_cl
            - (t_gb_loss + t_gbb) * w_c
            + m_p_loss * w_p
            + m_m_loss * w_m
            + m_add_loss * w_m
            + q_leak * dp
            + (q_r1 - q_r2) * dp
            + q_d1 * p_pr
            + q_d2 * p_ret
        )
        aux[A.P_CHARGE_NET] = p_pr * q_c1 + p_ret * q_c2
        aux[A.E_KINETIC] = 0.5 * (
            kp.m * (vx * vx + vy * vy)
            + kp.jz * wz * wz
            + kp.j_e * w_e * w_e
            + kp.j_c * w_c * w_c
            + kp.j_m * w_m * w_m
            + kp.j_dw * (w_l * w_l + w_r * w_r)
        )
        aux[A.E_FLUID] = 0.5 * kp.line_capacitance * (p_pr * p_pr + p_ret * p_ret)
        aux[A.FUEL] = fuel


@njit(cache=True, nogil=True)
def _band(z):  # type: ignore[no-untyped-def]
    """1 - tanh(z)^2: the slope of a tanh regularisation, 1 in the middle of its band."""
    t = math.tanh(z)
    return 1.0 - t * t


@njit(cache=True, nogil=True)
def _kink(g, w):  # type: ignore[no-untyped-def]
    """Which side of a kink at g = 0 the state is, as a ramp 0 .. 1 over a width w."""
    return _clip(0.5 + g / w, 0.0, 1.0)


@njit(cache=True, nogil=True)
def switch_openings(x, u, kp, out):  # type: ignore[no-untyped-def]
    """How far each switching element of ``rhs`` (state.W) is into its transition band,
    0 .. 1: the integrator's event detection (``_integrator.advance``). A stiff element's
    opening is the share of its full stiffness that acts (time constant: its entry in
    ``switch_time_constants`` over the opening); a kink's says which side of it the state is
    (0, 1, or 0.5 per kink crossed for two kinks in one row)."""
    p_pr = x[S.P_PR]
    p_ret = x[S.P_RET]
    w_e = x[S.W_ICE]
    out[W.RELIEF_PR] = _clip((p_pr - kp.p_relief) / kp.eps_p, 0.0, 1.0)
    out[W.RELIEF_RET] = _clip((p_ret - kp.p_relief) / kp.eps_p, 0.0, 1.0)
    out[W.MAKEUP_PR] = _clip((kp.p_charge - p_pr) / kp.eps_p, 0.0, 1.0)
    out[W.MAKEUP_RET] = _clip((kp.p_charge - p_ret) / kp.eps_p, 0.0, 1.0)
    running = u[U.ENGINE_ON] > 0.5
    stopped = not running and u[U.STARTER] <= 0.5
    out[W.ENGINE_HOLD] = _clip(-w_e / kp.eps_w, 0.0, 1.0) if stopped else 0.0
    # the leakage's slope goes with the flows it is a share of: the share of full pump flow
    nv_m = kp.nv_m / (1.0 - kp.nv_m)
    leak = kp.nv_p * abs(kp.d_p * x[S.E_P] * w_e / kp.i_pto) + nv_m * abs(kp.d_m * x[S.W_M])
    full = (kp.nv_p + nv_m) * kp.d_p * kp.w_full_pump
    out[W.LEAK_TURNOVER] = _band((p_pr - p_ret) / kp.eps_p) * min(leak / full, 1.0)
    i_g = u[U.GEAR_RATIO]
    if i_g != 0.0:
        zc = _clip((w_e - kp.w_clutch0) / (kp.w_clutch1 - kp.w_clutch0), 0.0, 1.0)
        cap = zc * zc * (3.0 - 2.0 * zc)
        out[W.CLUTCH_STICK] = cap * _band((w_e - i_g * x[S.W_CAR]) / kp.eps_clutch)
    else:
        out[W.CLUTCH_STICK] = 0.0
    w_l, w_r = drive_wheel_speeds(x[S.W_CAR], x[S.W_M], kp)
    out[W.DRIVE_WHEEL_L] = _band(w_l / kp.eps_w)
    out[W.DRIVE_WHEEL_R] = _band(w_r / kp.eps_w)
    gb = _clip(u[U.GB_BRAKE], 0.0, 1.0)
    out[W.GEARBOX_BRAKE] = _band(x[S.W_CAR] / kp.eps_w) if gb > 0.0 else 0.0
    # each track's stiffest contact: its sliding reference speed (rhs: vref) nearest eps_v
    ev2 = kp.eps_v * kp.eps_v
    n = kp.wheel_x.shape[0]
    vx = x[S.VX]
    vy = x[S.VY]
    wz = x[S.WZ]
    out[W.CONTACT_L] = 0.0
    out[W.CONTACT_R] = 0.0
    for i in range(2 * n):
        left = i < n
        y_i = kp.half_gauge if left else -kp.half_gauge
        vrx = vx - wz * y_i
        vry = vy + wz * kp.wheel_x[i % n]
        vt = (w_l if left else w_r) * kp.r_dw
        # slip stiffness mu R g(S) / vref (rhs): the share of its value at rest, S = 0 and
        # vref = eps_v. g(S) S0 = (1 - exp(-z)) / z falls as the slip saturates: a track
        # spinning up from rest loses most of its stiffness while vref is still ~eps_v
        vref = math.sqrt(max(vrx * vrx + vry * vry, vt * vt) + ev2)
        sx = vrx - vt
        z = math.sqrt(sx * sx + vry * vry) / (vref * kp.s0)
        saturation = 1.0 - 0.5 * z if z < 1e-6 else -math.expm1(-z) / z
        row = W.CONTACT_L if left else W.CONTACT_R
        out[row] = max(out[row], saturation * kp.eps_v / vref)
    if running:
        w_set = kp.w_idle + _clip(u[U.ACCEL], 0.0, 1.0) * kp.w_gov_span
        g = (w_set - w_e) / kp.w_droop  # fuel = clip(g, 0, 1): kinks at 0 and 1
        out[W.GOVERNOR] = 0.5 * (_kink(g, 0.02) + _kink(g - 1.0, 0.02))
    else:
        out[W.GOVERNOR] = 0.0
    h = _clip(u[U.PUMP_H], -1.0, 1.0)
    rate = (h - x[S.E_P]) / kp.act_tau  # clipped at +-act_rate
    out[W.ACTUATOR_RATE] = _kink(abs(rate) - kp.act_rate, 0.02 * kp.act_rate)
    # the lightest road wheel's static share left: relu(rz) kinks where it reaches zero
    out[W.WHEEL_LIFT] = _kink(-_lightest_load_share(x, kp), 0.02)
    out[W.ENGINE_AT_REST] = _band(w_e / kp.eps_w)
    # the motor's losses go with the line pressure: the share of their slope at relief
    dp_share = min(abs(p_pr - p_ret) / kp.p_relief, 1.0)
    out[W.MOTOR_AT_REST] = _band(x[S.W_M] / kp.eps_w) * dp_share


@njit(cache=True, nogil=True)
def _lightest_load_share(x, kp):  # type: ignore[no-untyped-def]
    """The smallest road-wheel load as a share of the static one, from the body's present
    accelerations estimated by its velocities' turn rate (a cheap proxy of rhs's exact load
    transfer: only its sign change matters here)."""
    n = kp.wheel_x.shape[0]
    ay = -x[S.WZ] * x[S.VX]
    r0 = kp.m * GRAVITY / (2 * n)
    gy = kp.m * kp.h_cg / (n * 2.0 * kp.half_gauge)
    return (r0 - gy * abs(ay)) / r0


@njit(cache=True, nogil=True)
def switch_time_constants(kp, u, out):  # type: ignore[no-untyped-def]
    """The shortest time constant (s) of each switching element (state.W) under the inputs u
    held over a tick: a sub-step must be no longer than about twice this to cross the
    element's band accurately. Kinks (no stiffness of their own) get a crossing resolution
    0: they are crossed, not resolved, and retake J on the other side."""
    e_v = kp.e_over_v
    out[W.RELIEF_PR] = 1.0 / (kp.k_relief * e_v)
    out[W.RELIEF_RET] = out[W.RELIEF_PR]
    out[W.MAKEUP_PR] = 1.0 / (kp.k_valve * e_v)
    out[W.MAKEUP_RET] = out[W.MAKEUP_PR]
    out[W.ENGINE_HOLD] = kp.j_e / kp.c_hold
    # leakage switching over eps_p, at full pump flow (the shortest it can be)
    leak = kp.nv_p + kp.nv_m / (1.0 - kp.nv_m)
    out[W.LEAK_TURNOVER] = kp.eps_p / (2.0 * e_v * leak * kp.d_p * kp.w_full_pump)
    a_k = kp.dw_per_car
    b_k = kp.dw_per_motor
    j_car = kp.j_c + 2.0 * a_k * a_k * kp.j_dw
    j_mot = kp.j_m + 2.0 * b_k * b_k * kp.j_dw
    i_g = u[U.GEAR_RATIO]
    # stuck clutch: slip stiffness cap / eps over the engine and the carrier in series
    inv_j = 1.0 / kp.j_e + i_g * i_g / j_car
    out[W.CLUTCH_STICK] = kp.eps_clutch / (kp.clutch_cap * inv_j)
    # a drive wheel at rest: brake and rolling resistance against what it turns (carrier
    # and motor, each with its share of the drive sides)
    inv_dw = a_k * a_k / j_car + b_k * b_k / j_mot
    t_stick = _clip(u[U.BRAKE], 0.0, 1.0) * kp.brake_torque
    t_stick += kp.f_roll * kp.m * GRAVITY * kp.r_dw * 0.5
    # the final drive's loss (1 - eta_fd) |ground torque| sticks too: at full grip the most
    # (a launch: the track's grip torque, not the brake, holds a wheel at rest)
    t_stick += (1.0 - kp.eta_fd) * max(kp.mu_x, kp.mu_y) * kp.m * GRAVITY * kp.r_dw * 0.5
    out[W.DRIVE_WHEEL_L] = kp.eps_w / (t_stick * inv_dw)
    out[W.DRIVE_WHEEL_R] = out[W.DRIVE_WHEEL_L]
    gb = max(_clip(u[U.GB_BRAKE], 0.0, 1.0), 1e-3)
    out[W.GEARBOX_BRAKE] = kp.eps_w * j_car / (gb * kp.gb_brake_torque)
    # sliding at a reference speed of eps_v: force slope mu R / (S0 eps_v) against the body
    # and, through the drive wheel, the drivetrain (the lighter of the two)
    mu = max(kp.mu_x, kp.mu_y)
    m_track = min(kp.m, 2.0 / (inv_dw * kp.r_dw * kp.r_dw))
    out[W.CONTACT_L] = kp.s0 * kp.eps_v * m_track / (mu * kp.m * GRAVITY)
    out[W.CONTACT_R] = out[W.CONTACT_L]
    kink = 0.0  # no stiffness: crossed, not resolved (see _integrator._switched)
    out[W.GOVERNOR] = kink
    out[W.ACTUATOR_RATE] = kink
    out[W.WHEEL_LIFT] = kink
    out[W.ENGINE_AT_REST] = kp.eps_w * kp.j_e / (kp.fric0 + kp.starter_torque)
    # rhs: m_m_loss + m_add_loss, each ~ tanh(w_m / eps_w), at the relief pressure
    t_motor = kp.d_m * kp.p_relief * (kp.nm_m + (1.0 - kp.eta_add) * (1.0 + kp.nm_m))
    out[W.MOTOR_AT_REST] = kp.eps_w * j_mot / t_motor


@njit(cache=True, nogil=True)
def rhs_alloc(x, u, pv):  # type: ignore[no-untyped-def]
    """Derivatives into a new array: for the scipy reference, not for the real-time path."""
    kp = unpack(pv)
    dx = np.empty(N_STATE)
    wk = np.empty(work_size(kp.wheel_x.shape[0]))
    rhs(x, u, kp, dx, dx[:0], wk)
    return dx


@njit(cache=True, nogil=True)
def evaluate(x, u, pv, dx, aux, wk):  # type: ignore[no-untyped-def]
    """rhs with packed parameters: derivatives, auxiliaries and per-wheel data at one state."""
    rhs(x, u, unpack(pv), dx, aux, wk)


@njit(cache=True, nogil=True)
def evaluate_many(x, u, pv, n):  # type: ignore[no-untyped-def]
    """n derivative evaluations at one state (the benchmark's unit of cost)."""
    kp = unpack(pv)
    dx = np.empty(N_STATE)
    wk = np.empty(work_size(kp.wheel_x.shape[0]))
    acc = 0.0
    for _ in range(n):
        rhs(x, u, kp, dx, dx[:0], wk)
        acc += dx[0]
    return acc
