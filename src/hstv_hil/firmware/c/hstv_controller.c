/* See hstv_controller.h. Each function names the Python function it follows; expressions keep
 * Python's order of evaluation (left to right) and its min/max tie rules, so that the results
 * are the same doubles. Build without -ffast-math and without FMA contraction (C99 mode does
 * not contract: -ffp-contract=off is GCC's default for -std=c99). */
#include "hstv_controller.h"

#include <math.h>

/* Python's max(a, b) / min(a, b): the first argument unless the second is strictly beyond. */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* ---- calibration (control/calibration.py) ---- */

static double gear_ratio(const hstv_calibration_t *cal, int gear, int *known)
{
    *known = 1;
    if (gear == -1) return cal->reverse_ratio;
    if (gear == 0) return 0.0;
    if (gear >= 1 && gear <= cal->forward_gears) return cal->forward_ratios[gear - 1];
    *known = 0;
    return 0.0;
}

/* Calibration.speed_difference_per_h */
static double speed_difference_per_h(const hstv_calibration_t *cal, double engine_rad_s)
{
    double eta = cal->pump_volumetric_efficiency * cal->motor_volumetric_efficiency;
    double motor_per_h = eta * cal->pump_displacement_cm3 / cal->motor_displacement_cm3;
    double per_motor = 2.0 / (cal->planetary_k * cal->add_ratio * cal->final_drive_ratio);
    return per_motor * motor_per_h * engine_rad_s / cal->pto_ratio;
}

/* _segment: x lies a fraction *f of the way from axis[i] to axis[i + 1], held at the ends */
static int segment(const double *axis, int n, double x, double *f)
{
    int i = 0;
    if (!(x > axis[0])) {
        *f = 0.0;
        return 0;
    }
    if (x >= axis[n - 1]) {
        *f = 1.0;
        return n - 2;
    }
    while (x > axis[i + 1]) i++;
    *f = (x - axis[i]) / (axis[i + 1] - axis[i]);
    return i;
}

/* _same_lateral: beyond the map's speeds, the curvature of the same lateral acceleration at
 * the nearest speed */
static double same_lateral(const double *speeds, int n, double v, double k)
{
    double edge = py_min(py_max(v, speeds[0]), speeds[n - 1]);
    double r = (v != edge && edge > 0.0) ? v / edge : 1.0;
    return k * (r * r);
}

/* Calibration.slip_factor and GearSlipMap.at */
static double slip_factor(const hstv_calibration_t *cal, int gear, double speed, double k)
{
    int g, ns, nk, i, j;
    double fi, fj, lo, hi;
    const double *c, *v;
    if (gear == -1)
        g = HSTV_SLIP_MAPS - 1;
    else if (gear >= 1 && gear <= cal->forward_gears)
        g = gear - 1;
    else
        return 1.0; /* N, or not a gear */
    if (cal->slip_speeds[g] == 0) return 1.0;
    ns = cal->slip_speeds[g];
    nk = cal->slip_curvatures[g];
    v = &cal->slip_speed_m_s[g * HSTV_SLIP_MAP_MAX_POINTS];
    i = segment(v, ns, fabs(speed), &fi);
    j = segment(&cal->slip_curvature_1_m[g * HSTV_SLIP_MAP_MAX_POINTS], nk,
                same_lateral(v, ns, fabs(speed), fabs(k)), &fj);
    c = &cal->slip_map[g * HSTV_SLIP_MAP_MAX_POINTS * HSTV_SLIP_MAP_MAX_POINTS];
    lo = c[i * nk + j] + fj * (c[i * nk + j + 1] - c[i * nk + j]);
    hi = c[(i + 1) * nk + j] + fj * (c[(i + 1) * nk + j + 1] - c[(i + 1) * nk + j]);
    return lo + fi * (hi - lo);
}

/* ---- laws (control/laws.py) ---- */

/* SteeringLaw.deflection */
static double deflection(const hstv_config_t *cfg, double alpha_deg)
{
    double beyond = fabs(alpha_deg) - cfg->dead_zone_deg;
    double u;
    if (beyond <= 0.0) return 0.0;
    u = py_min(beyond / (cfg->alpha_max_deg - cfg->dead_zone_deg), 1.0);
    return copysign(u, alpha_deg);
}

/* SteeringLaw.is_turned */
static int is_turned(const hstv_config_t *cfg, double alpha_deg)
{
    return fabs(alpha_deg) > cfg->dead_zone_deg;
}

/* SteeringLaw.required_curvature */
static double required_curvature(const hstv_config_t *cfg, double alpha_deg, double speed_m_s)
{
    double u = deflection(cfg, alpha_deg);
    if (cfg->law == HSTV_LAW_LINEAR) return u * cfg->k_max_1_m;
    if (cfg->law == HSTV_LAW_PROGRESSIVE) {
        double a = 3.0 / (cfg->centre_to_lock_ratio + 2.0);
        return cfg->k_max_1_m * (a * u + (1.0 - a) * u * u * u);
    }
    if (cfg->law == HSTV_LAW_SPEED_LIMITED) {
        double k_lim = cfg->lateral_accel_max_m_s2 / py_max(speed_m_s * speed_m_s, 1e-9);
        return u * py_min(cfg->k_max_1_m, k_lim);
    }
    return 0.0;
}

/* pump_feedforward (Eqs. 15-16) */
static double pump_feedforward(const hstv_calibration_t *cal, double k_req, int gear)
{
    int known;
    double i_gb = gear_ratio(cal, gear, &known), eta, q_p;
    if (i_gb == 0.0) return 0.0;
    eta = cal->pump_volumetric_efficiency * cal->motor_volumetric_efficiency;
    q_p = k_req * (1.0 + cal->planetary_k) * cal->pto_ratio * cal->add_ratio / (i_gb * eta) *
          cal->motor_displacement_cm3 * cal->track_base_m / 2.0;
    return q_p / cal->pump_displacement_cm3;
}

/* ---- fault detection (control/faults.py FaultMonitor) ---- */

static void monitor_reset(hstv_controller_t *c)
{
    int i;
    c->pending_fault = HSTV_FAULT_NONE;
    c->pending_ticks = 0;
    for (i = 0; i < 2; i++) {
        c->stuck[i].value = NAN;
        c->stuck[i].since_s = 0.0;
        c->stuck[i].other_at_change = 0.0;
    }
    c->implausible_active = 0;
    c->implausible_since_s = 0.0;
    c->last_fault_s = -HUGE_VAL;
}

/* _Stuck.update */
static int stuck_update(hstv_stuck_t *s, double value, double other, double t,
                        const hstv_config_t *p)
{
    int moved;
    if (value != s->value) {
        s->value = value;
        s->since_s = t;
        s->other_at_change = other;
        return 0;
    }
    moved = fabs(other - s->other_at_change) > p->stuck_other_change_rad_s;
    return moved && t - s->since_s >= p->stuck_time_s;
}

/* FaultMonitor._instant_fault */
static int instant_fault(const hstv_controller_t *c, const hstv_measurements_t *m)
{
    const hstv_config_t *p = &c->cfg;
    int known;
    if (!(m->sensor_ok & HSTV_OK_WHEEL_LEFT) || !isfinite(m->wheel_left_rad_s))
        return HSTV_WHEEL_LEFT_MISSING;
    if (!(m->sensor_ok & HSTV_OK_WHEEL_RIGHT) || !isfinite(m->wheel_right_rad_s))
        return HSTV_WHEEL_RIGHT_MISSING;
    if (!(m->sensor_ok & HSTV_OK_ENGINE) || !isfinite(m->engine_rad_s)) return HSTV_ENGINE_MISSING;
    if (fabs(m->wheel_left_rad_s) > p->wheel_speed_max_rad_s) return HSTV_WHEEL_LEFT_OUT_OF_RANGE;
    if (fabs(m->wheel_right_rad_s) > p->wheel_speed_max_rad_s)
        return HSTV_WHEEL_RIGHT_OUT_OF_RANGE;
    if (!(p->engine_speed_min_rad_s <= m->engine_rad_s &&
          m->engine_rad_s <= p->engine_speed_max_rad_s))
        return HSTV_ENGINE_OUT_OF_RANGE;
    (void)gear_ratio(&c->cal, m->gear, &known);
    if (!known) return HSTV_GEAR_UNKNOWN;
    return HSTV_FAULT_NONE;
}

/* FaultMonitor._debounced */
static int debounced(hstv_controller_t *c, int fault)
{
    if (fault == HSTV_FAULT_NONE || fault != c->pending_fault) {
        c->pending_fault = fault;
        c->pending_ticks = 0;
    }
    /* saturating: a fault pending for 2^31 ticks (248 days) must not wrap to "not yet" */
    if (fault != HSTV_FAULT_NONE && c->pending_ticks < c->cfg.debounce_ticks) c->pending_ticks++;
    return c->pending_ticks >= c->cfg.debounce_ticks ? fault : HSTV_FAULT_NONE;
}

/* FaultMonitor._kinematic_fault */
static int kinematic_fault(hstv_controller_t *c, const hstv_measurements_t *m, double t)
{
    const hstv_config_t *p = &c->cfg;
    double left = m->wheel_left_rad_s, right = m->wheel_right_rad_s, limit;
    int stuck_l = stuck_update(&c->stuck[0], left, right, t, p);
    int stuck_r = stuck_update(&c->stuck[1], right, left, t, p);
    if (stuck_l) return HSTV_WHEEL_LEFT_STUCK;
    if (stuck_r) return HSTV_WHEEL_RIGHT_STUCK;
    limit = speed_difference_per_h(&c->cal, m->engine_rad_s) /
            (c->cal.pump_volumetric_efficiency * c->cal.motor_volumetric_efficiency);
    if (fabs(right - left) > limit * (1.0 + p->implausible_margin) + p->implausible_offset_rad_s) {
        if (!c->implausible_active) {
            c->implausible_active = 1;
            c->implausible_since_s = t;
        }
        if (t - c->implausible_since_s >= p->implausible_time_s - 1e-9)
            return HSTV_WHEEL_SPEEDS_IMPLAUSIBLE;
    } else {
        c->implausible_active = 0;
    }
    return HSTV_FAULT_NONE;
}

/* FaultMonitor.check */
static int monitor_check(hstv_controller_t *c, const hstv_measurements_t *m, double t)
{
    int fault = debounced(c, instant_fault(c, m));
    if (fault == HSTV_FAULT_NONE && c->pending_fault == HSTV_FAULT_NONE)
        fault = kinematic_fault(c, m, t);
    if (fault != HSTV_FAULT_NONE) c->last_fault_s = t;
    return fault;
}

/* ---- the loop (control/controller.py Controller) ---- */

/* fsm.next_mode over fsm.TRANSITIONS, rows in order */
static int next_mode(int mode, int turned, int pivot, int fault, int recovered)
{
    if (mode != HSTV_TRN_EMERGENCY && fault) return HSTV_TRN_EMERGENCY;
    switch (mode) {
    case HSTV_STRAIGHT:
        if (pivot) return HSTV_TRN_B2;
        if (turned) return HSTV_TRN_DEFAULT;
        return mode;
    case HSTV_TRN_DEFAULT:
        if (pivot) return HSTV_TRN_B2;
        if (!turned) return HSTV_STRAIGHT;
        return mode;
    case HSTV_TRN_B2:
        if (!turned && !pivot) return HSTV_STRAIGHT;
        if (turned && !pivot) return HSTV_TRN_DEFAULT;
        return mode;
    default:
        if (recovered && !turned) return HSTV_STRAIGHT;
        return mode;
    }
}

/* Controller._gain */
static double loop_gain(const hstv_controller_t *c, double engine_rad_s)
{
    return speed_difference_per_h(&c->cal, py_max(c->cfg.min_engine_rad_s, engine_rad_s));
}

/* AntiStall.authority */
static double authority(const hstv_config_t *cfg, double engine_rad_s)
{
    double span = cfg->full_authority_rad_s - cfg->stopped_below_rad_s;
    if (!isfinite(engine_rad_s)) return 1.0;
    return py_min(py_max((engine_rad_s - cfg->stopped_below_rad_s) / span, 0.0), 1.0);
}

/* Controller._limit */
static void limit_h(hstv_controller_t *c, double h_target, double auth)
{
    double step = c->cfg.h_rate_limit_per_s * HSTV_TASK_PERIOD_S, rate_limited;
    if (!isfinite(h_target)) return; /* hold h: a missing signal not yet debounced */
    rate_limited = py_min(py_max(h_target, c->h - step), c->h + step);
    c->h = py_min(py_max(rate_limited, -auth), auth);
}

/* Controller._pi */
static void pi_step(hstv_controller_t *c, double error_rad_s, double h_ff, double engine_rad_s,
                    double auth)
{
    const hstv_config_t *p = &c->cfg;
    double gain = loop_gain(c, engine_rad_s);
    double h_wanted = h_ff + (p->proportional_gain * error_rad_s + c->integral_rad_s) / gain;
    double step = p->h_rate_limit_per_s * HSTV_TASK_PERIOD_S;
    double upper = py_min(auth, c->h + step), lower = py_max(-auth, c->h - step);
    int pushing_out =
        (h_wanted > upper && error_rad_s > 0.0) || (h_wanted < lower && error_rad_s < 0.0);
    if (!pushing_out && isfinite(error_rad_s)) {
        double limit = p->integral_limit * gain;
        double i = c->integral_rad_s + HSTV_TASK_PERIOD_S * p->integral_gain_1_s * error_rad_s;
        c->integral_rad_s = py_min(py_max(i, -limit), limit);
    }
    c->p_term_rad_s = p->proportional_gain * error_rad_s;
    limit_h(c, h_ff + (p->proportional_gain * error_rad_s + c->integral_rad_s) / gain, auth);
}

/* Controller._tracks */
static int tracks(const hstv_config_t *cfg, double dw_req, double dw_meas)
{
    return fabs(dw_req - dw_meas) <= cfg->fb_adapt_tracking_tolerance * fabs(dw_req);
}

/* Controller._adapted */
static double adapted(const hstv_config_t *cfg, double correction, double target, double est)
{
    double rel_err, k;
    if (target == 0.0) return correction;
    rel_err = py_min(py_max((target - est) / target, -1.0), 1.0);
    k = correction + cfg->fb_integral_gain_1_s * rel_err * HSTV_TASK_PERIOD_S;
    return py_min(py_max(k, cfg->fb_correction_min), cfg->fb_correction_max);
}

static int has_slip_map(const hstv_calibration_t *cal)
{
    int g;
    for (g = 0; g < HSTV_SLIP_MAPS; g++)
        if (cal->slip_speeds[g] != 0) return 1;
    return 0;
}

void hstv_controller_init(hstv_controller_t *c, const hstv_calibration_t *cal,
                          const hstv_config_t *cfg)
{
    c->cal = *cal;
    c->cfg = *cfg;
    hstv_controller_reset(c);
}

int hstv_config_valid(const hstv_calibration_t *cal, const hstv_config_t *cfg)
{
    int g;
    if (cal->forward_gears < 1 || cal->forward_gears > HSTV_MAX_FORWARD_GEARS) return 0;
    if (cfg->law < HSTV_LAW_LINEAR || cfg->law > HSTV_LAW_HARD_LINK) return 0;
    for (g = 0; g < HSTV_SLIP_MAPS; g++) {
        int ns = cal->slip_speeds[g], nk = cal->slip_curvatures[g];
        if (ns == 0 && nk == 0) continue;
        if (ns < 2 || nk < 2 || ns > HSTV_SLIP_MAP_MAX_POINTS || nk > HSTV_SLIP_MAP_MAX_POINTS)
            return 0;
    }
    return 1;
}

/* Controller.reset: the state as at start, with the calibration and config it holds */
void hstv_controller_reset(hstv_controller_t *c)
{
    const hstv_config_t *cfg = &c->cfg;
    const hstv_calibration_t *cal = &c->cal;
    c->ticks = 0;
    monitor_reset(c);
    c->mode = HSTV_STRAIGHT;
    c->fault = HSTV_FAULT_NONE;
    c->h = 0.0;
    c->integral_rad_s = 0.0;
    /* CurvatureFeedback.initial */
    c->correction = cfg->feedback_enabled && !has_slip_map(cal)
                        ? py_min(py_max(cal->slip_correction, cfg->fb_correction_min),
                                 cfg->fb_correction_max)
                        : 1.0;
    c->pivot_correction = 1.0;
    c->factor = c->correction;
    c->dw_req_rad_s = 0.0;
    c->dw_meas_rad_s = 0.0;
    c->k_req_1_m = 0.0;
    c->k_cmd_1_m = 0.0;
    c->p_term_rad_s = 0.0;
}

/* Controller.step */
hstv_command_t hstv_controller_step(hstv_controller_t *c, const hstv_measurements_t *m)
{
    const hstv_config_t *cfg = &c->cfg;
    const hstv_calibration_t *cal = &c->cal;
    double t = (double)c->ticks * HSTV_TASK_PERIOD_S;
    int fault = monitor_check(c, m, t);
    double speed = 0.5 * (m->wheel_left_rad_s + m->wheel_right_rad_s) * cal->drive_wheel_radius_m;
    int turned = is_turned(cfg, m->steering_angle_deg);
    int pivot = m->turn_in_place && m->gear == 0 && fabs(speed) < cfg->pivot_speed_limit_m_s;
    int recovered = t - c->last_fault_s >= cfg->recovery_time_s;
    int mode = next_mode(c->mode, turned, pivot, fault != HSTV_FAULT_NONE, recovered);
    double dw_meas = m->wheel_right_rad_s - m->wheel_left_rad_s;
    double auth = authority(cfg, m->engine_rad_s);
    double h_ff, dw_req = 0.0, k_req = 0.0, k_cmd = 0.0;
    int closed = 0, k_est_known;
    double k_est = 0.0, factor = c->correction; /* k_cmd / k_req; other modes: as held */
    hstv_command_t out;

    if (mode != HSTV_TRN_EMERGENCY) c->fault = HSTV_FAULT_NONE;
    else if (c->mode != HSTV_TRN_EMERGENCY) c->fault = fault;
    c->mode = mode;
    c->ticks++;

    /* estimate.actual_curvature */
    k_est_known = (m->sensor_ok & HSTV_OK_GYRO) && !(fabs(speed) < cfg->fb_min_speed_m_s) &&
                  isfinite(m->yaw_rate_rad_s);
    if (k_est_known) k_est = m->yaw_rate_rad_s / speed;

    if (mode == HSTV_TRN_EMERGENCY) {
        h_ff = deflection(cfg, m->steering_angle_deg) * cfg->emergency_h_at_lock;
    } else if (auth == 0.0) { /* the engine stopped: no pump authority */
        h_ff = 0.0;
    } else if (mode == HSTV_TRN_B2) { /* Controller._pivot */
        double yaw_req = deflection(cfg, m->steering_angle_deg) * cfg->pivot_yaw_rate_max_rad_s;
        dw_req = yaw_req * c->pivot_correction * cal->track_base_m / cal->drive_wheel_radius_m;
        if (cfg->feedback_enabled && (m->sensor_ok & HSTV_OK_GYRO) && tracks(cfg, dw_req, dw_meas))
            c->pivot_correction = adapted(cfg, c->pivot_correction, yaw_req, m->yaw_rate_rad_s);
        h_ff = dw_req / loop_gain(c, m->engine_rad_s);
        closed = 1;
    } else if (cfg->law == HSTV_LAW_HARD_LINK) {
        h_ff = deflection(cfg, m->steering_angle_deg) * cfg->hard_link_h_at_lock;
    } else { /* Controller._curvature */
        k_req = required_curvature(cfg, m->steering_angle_deg, fabs(speed));
        factor = slip_factor(cal, m->gear, speed, k_req) * c->correction;
        k_cmd = k_req * factor;
        dw_req = k_cmd * 0.5 * (m->wheel_left_rad_s + m->wheel_right_rad_s) * cal->track_base_m;
        if (m->gear == 0) h_ff = dw_req / loop_gain(c, m->engine_rad_s);
        else h_ff = pump_feedforward(cal, k_cmd, m->gear);
        if (cfg->feedback_enabled && k_est_known && fabs(k_req) >= cfg->fb_min_curvature_1_m &&
            tracks(cfg, dw_req, dw_meas))
            c->correction = adapted(cfg, c->correction, k_req, k_est);
        closed = 1;
    }
    if (closed) {
        pi_step(c, dw_req - dw_meas, h_ff, m->engine_rad_s, auth);
    } else {
        c->integral_rad_s = 0.0;
        c->p_term_rad_s = 0.0;
        limit_h(c, h_ff, auth);
    }
    c->factor = factor;
    c->k_req_1_m = k_req;
    c->k_cmd_1_m = k_cmd;
    c->dw_req_rad_s = dw_req;
    c->dw_meas_rad_s = dw_meas;
    out.pump_h = c->h;
    out.gearbox_brake = mode == HSTV_TRN_B2;
    out.mode = mode;
    out.fault = c->fault;
    out.curvature_req_1_m = k_req;
    return out;
}
