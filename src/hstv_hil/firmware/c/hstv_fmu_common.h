/* What the FMI 2.0 and 3.0 wrappers of the core share (hstv_fmi2.c, hstv_fmi3.c): the
 * instance's state (the parameters, the inputs, the core, the last command) and its access
 * by value reference, from hstv_fmu_vars.h. Each function returns 0 for a value reference
 * it does not have (or may not set), 1 otherwise. Header only: each wrapper is one file. */
#ifndef HSTV_FMU_COMMON_H
#define HSTV_FMU_COMMON_H

#include <stddef.h>
#include <string.h>

#include "hstv_calibration.h"
#include "hstv_controller.h"
#include "hstv_fmu_vars.h"

typedef struct {
    hstv_calibration_t cal; /* the parameters */
    hstv_config_t cfg;
    hstv_controller_t core;
    hstv_measurements_t m; /* the inputs */
    hstv_command_t out;
    int initialized;
    double time;
} hstv_fmu_t;

static void *fmu_param(hstv_fmu_t *s, unsigned vr, int integer)
{
    size_t i;
    for (i = 0; i < HSTV_FMU_PARAMS_N; i++)
        if (HSTV_FMU_PARAMS[i].vr == vr && HSTV_FMU_PARAMS[i].integer == integer)
            return (char *)(HSTV_FMU_PARAMS[i].in_cfg ? (void *)&s->cfg : (void *)&s->cal) +
                   HSTV_FMU_PARAMS[i].offset;
    return NULL;
}

static double *fmu_real(hstv_fmu_t *s, unsigned vr)
{
    switch (vr) {
    case HSTV_VR_STEERING_ANGLE_DEG: return &s->m.steering_angle_deg;
    case HSTV_VR_ACCELERATOR: return &s->m.accelerator;
    case HSTV_VR_WHEEL_LEFT_RAD_S: return &s->m.wheel_left_rad_s;
    case HSTV_VR_WHEEL_RIGHT_RAD_S: return &s->m.wheel_right_rad_s;
    case HSTV_VR_ENGINE_RAD_S: return &s->m.engine_rad_s;
    case HSTV_VR_YAW_RATE_RAD_S: return &s->m.yaw_rate_rad_s;
    case HSTV_VR_PUMP_H: return &s->out.pump_h;
    case HSTV_VR_CURVATURE_REQ_1_M: return &s->out.curvature_req_1_m;
    case HSTV_VR_FACTOR: return &s->core.factor;
    case HSTV_VR_DW_REQ_RAD_S: return &s->core.dw_req_rad_s;
    case HSTV_VR_DW_MEAS_RAD_S: return &s->core.dw_meas_rad_s;
    default: return (double *)fmu_param(s, vr, 0);
    }
}

static int fmu_get_real(hstv_fmu_t *s, unsigned vr, double *v)
{
    double *p = fmu_real(s, vr);
    if (p == NULL) return 0;
    *v = *p;
    return 1;
}

/* inputs and the tunable (double) parameters: a parameter reaches the core at its next step */
static int fmu_set_real(hstv_fmu_t *s, unsigned vr, double v)
{
    double *p = fmu_real(s, vr);
    if (p == NULL || (vr >= HSTV_VR_PUMP_H && vr < HSTV_VR_FIRST_PARAMETER)) return 0;
    *p = v;
    if (vr >= HSTV_VR_FIRST_PARAMETER && s->initialized) {
        s->core.cal = s->cal;
        s->core.cfg = s->cfg;
    }
    return 1;
}

static int fmu_get_int(hstv_fmu_t *s, unsigned vr, int *v)
{
    int *p;
    if (vr == HSTV_VR_SENSOR_OK) {
        *v = (int)s->m.sensor_ok;
        return 1;
    }
    p = vr == HSTV_VR_GEAR    ? &s->m.gear
        : vr == HSTV_VR_MODE  ? &s->out.mode
        : vr == HSTV_VR_FAULT ? &s->out.fault
                              : (int *)fmu_param(s, vr, 1);
    if (p == NULL) return 0;
    *v = *p;
    return 1;
}

/* inputs, and the structural (int) parameters before initialisation only: fixed */
static int fmu_set_int(hstv_fmu_t *s, unsigned vr, int v)
{
    int *p;
    if (vr == HSTV_VR_SENSOR_OK) {
        s->m.sensor_ok = (unsigned)v;
        return 1;
    }
    if (vr == HSTV_VR_GEAR) {
        s->m.gear = v;
        return 1;
    }
    p = (int *)fmu_param(s, vr, 1);
    if (p == NULL || s->initialized) return 0;
    *p = v;
    return 1;
}

static int fmu_get_bool(const hstv_fmu_t *s, unsigned vr, int *v)
{
    if (vr == HSTV_VR_TURN_IN_PLACE) *v = s->m.turn_in_place != 0;
    else if (vr == HSTV_VR_GEARBOX_BRAKE) *v = s->out.gearbox_brake != 0;
    else return 0;
    return 1;
}

static int fmu_set_bool(hstv_fmu_t *s, unsigned vr, int v)
{
    if (vr != HSTV_VR_TURN_IN_PLACE) return 0;
    s->m.turn_in_place = v != 0;
    return 1;
}

static void fmu_defaults(hstv_fmu_t *s)
{
    s->cal = HSTV_CALIBRATION;
    s->cfg = HSTV_CONFIG;
    memset(&s->m, 0, sizeof s->m);
    s->m.sensor_ok = HSTV_OK_WHEEL_LEFT | HSTV_OK_WHEEL_RIGHT | HSTV_OK_ENGINE | HSTV_OK_GYRO;
    memset(&s->out, 0, sizeof s->out);
    s->initialized = 0;
    s->time = 0.0;
}

/* the core from the parameters; 0 when they leave it invalid (hstv_config_valid) */
static int fmu_initialize(hstv_fmu_t *s)
{
    if (!hstv_config_valid(&s->cal, &s->cfg)) return 0;
    hstv_controller_init(&s->core, &s->cal, &s->cfg);
    s->initialized = 1;
    return 1;
}

/* h seconds: one core step per 10 ms; 0 unless h is a whole number of them */
static int fmu_do_step(hstv_fmu_t *s, double h)
{
    long k, steps = (long)(h / HSTV_TASK_PERIOD_S + 0.5);
    double off = (double)steps * HSTV_TASK_PERIOD_S - h;
    if (!s->initialized || steps < 1 || off > 1e-9 || off < -1e-9) return 0;
    for (k = 0; k < steps; k++) s->out = hstv_controller_step(&s->core, &s->m);
    s->time += h;
    return 1;
}

#endif
