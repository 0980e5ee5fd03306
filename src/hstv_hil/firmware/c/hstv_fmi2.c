/* The C core as an FMI 2.0 co-simulation FMU (hstv-hil firmware fmu): one instance holds the
 * calibration and config (the FMU's parameters), the inputs and the core's state; each
 * 10 ms of a doStep is one hstv_controller_step. The variables and their value references
 * come from hstv_fmu_vars.h, generated with modelDescription.xml from the same tables. */
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hstv_calibration.h"
#include "hstv_controller.h"
#include "hstv_fmu_vars.h"

typedef struct {
    hstv_calibration_t cal;
    hstv_config_t cfg;
    hstv_controller_t core;
    hstv_measurements_t m;
    hstv_command_t out;
    int initialized;
    double time;
    const fmi2CallbackFunctions *cb;
    fmi2String name;
} instance_t;

static void say(instance_t *s, fmi2Status status, const char *message)
{
    if (s->cb != NULL && s->cb->logger != NULL)
        s->cb->logger(s->cb->componentEnvironment, s->name, status, "hstv", message);
}

static double *real_at(instance_t *s, fmi2ValueReference vr)
{
    size_t i;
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
    default: break;
    }
    for (i = 0; i < HSTV_FMU_PARAMS_N; i++)
        if (HSTV_FMU_PARAMS[i].vr == vr && !HSTV_FMU_PARAMS[i].integer)
            return (double *)((char *)(HSTV_FMU_PARAMS[i].in_cfg ? (void *)&s->cfg
                                                                  : (void *)&s->cal) +
                              HSTV_FMU_PARAMS[i].offset);
    return NULL;
}

static int *int_at(instance_t *s, fmi2ValueReference vr, int *is_param)
{
    size_t i;
    *is_param = 0;
    switch (vr) {
    case HSTV_VR_GEAR: return &s->m.gear;
    case HSTV_VR_MODE: return &s->out.mode;
    case HSTV_VR_FAULT: return &s->out.fault;
    default: break;
    }
    for (i = 0; i < HSTV_FMU_PARAMS_N; i++)
        if (HSTV_FMU_PARAMS[i].vr == vr && HSTV_FMU_PARAMS[i].integer) {
            *is_param = 1;
            return (int *)((char *)(HSTV_FMU_PARAMS[i].in_cfg ? (void *)&s->cfg : (void *)&s->cal) +
                           HSTV_FMU_PARAMS[i].offset);
        }
    return NULL;
}

static int is_real_param(fmi2ValueReference vr)
{
    return vr >= HSTV_VR_FIRST_PARAMETER;
}

/* the parameters, after a change: to the running core as well (tunable, at the next step) */
static void to_core(instance_t *s)
{
    if (s->initialized) {
        s->core.cal = s->cal;
        s->core.cfg = s->cfg;
    }
}

static int valid(const instance_t *s)
{
    int g;
    if (s->cal.forward_gears < 1 || s->cal.forward_gears > HSTV_MAX_FORWARD_GEARS) return 0;
    if (s->cfg.law < HSTV_LAW_LINEAR || s->cfg.law > HSTV_LAW_HARD_LINK) return 0;
    for (g = 0; g < HSTV_SLIP_MAPS; g++) {
        int ns = s->cal.slip_speeds[g], nk = s->cal.slip_curvatures[g];
        if (ns == 0 && nk == 0) continue;
        if (ns < 2 || nk < 2 || ns > HSTV_SLIP_MAP_MAX_POINTS || nk > HSTV_SLIP_MAP_MAX_POINTS)
            return 0;
    }
    return 1;
}

static void defaults(instance_t *s)
{
    s->cal = HSTV_CALIBRATION;
    s->cfg = HSTV_CONFIG;
    memset(&s->m, 0, sizeof s->m);
    s->m.sensor_ok = HSTV_OK_WHEEL_LEFT | HSTV_OK_WHEEL_RIGHT | HSTV_OK_ENGINE | HSTV_OK_GYRO;
    memset(&s->out, 0, sizeof s->out);
    s->initialized = 0;
    s->time = 0.0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)c;
    (void)on;
    (void)n;
    (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    instance_t *s;
    (void)location;
    (void)visible;
    (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, HSTV_FMU_GUID) != 0)
        return NULL;
    s = (instance_t *)calloc(1, sizeof *s);
    if (s == NULL) return NULL;
    s->cb = cb;
    s->name = name;
    defaults(s);
    return s;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    (void)tol_defined;
    (void)tol;
    (void)stop_defined;
    (void)stop;
    ((instance_t *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    instance_t *s = (instance_t *)c;
    if (!valid(s)) {
        say(s, fmi2Error, "a parameter leaves the core invalid (gear count, law, map points)");
        return fmi2Error;
    }
    hstv_controller_init(&s->core, &s->cal, &s->cfg);
    s->initialized = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    defaults((instance_t *)c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    size_t i;
    for (i = 0; i < n; i++) {
        double *p = real_at((instance_t *)c, vr[i]);
        if (p == NULL) return fmi2Error;
        v[i] = *p;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[])
{
    instance_t *s = (instance_t *)c;
    size_t i;
    int params = 0;
    for (i = 0; i < n; i++) {
        double *p = real_at(s, vr[i]);
        if (p == NULL || (vr[i] >= HSTV_VR_PUMP_H && vr[i] < HSTV_VR_FIRST_PARAMETER))
            return fmi2Error; /* unknown, or an output */
        *p = v[i];
        params |= is_real_param(vr[i]);
    }
    if (params) to_core(s);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[])
{
    instance_t *s = (instance_t *)c;
    size_t i;
    int is_param;
    for (i = 0; i < n; i++) {
        int *p = int_at(s, vr[i], &is_param);
        if (vr[i] == HSTV_VR_SENSOR_OK) v[i] = (fmi2Integer)s->m.sensor_ok;
        else if (p == NULL) return fmi2Error;
        else v[i] = *p;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[])
{
    instance_t *s = (instance_t *)c;
    size_t i;
    int is_param;
    for (i = 0; i < n; i++) {
        int *p = int_at(s, vr[i], &is_param);
        if (vr[i] == HSTV_VR_SENSOR_OK) {
            s->m.sensor_ok = (unsigned)v[i];
            continue;
        }
        if (p == NULL || vr[i] == HSTV_VR_MODE || vr[i] == HSTV_VR_FAULT) return fmi2Error;
        if (is_param && s->initialized) return fmi2Error; /* structural: fixed */
        *p = v[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[])
{
    instance_t *s = (instance_t *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == HSTV_VR_TURN_IN_PLACE) v[i] = s->m.turn_in_place != 0;
        else if (vr[i] == HSTV_VR_GEARBOX_BRAKE) v[i] = s->out.gearbox_brake != 0;
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[])
{
    instance_t *s = (instance_t *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] != HSTV_VR_TURN_IN_PLACE) return fmi2Error;
        s->m.turn_in_place = v[i] != 0;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[])
{
    (void)c;
    (void)vr;
    (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[])
{
    (void)c;
    (void)vr;
    (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    instance_t *s = (instance_t *)c;
    long k, steps = (long)(h / HSTV_TASK_PERIOD_S + 0.5);
    (void)t;
    (void)no_prior;
    if (!s->initialized) return fmi2Error;
    if (steps < 1 || (double)steps * HSTV_TASK_PERIOD_S - h > 1e-9 ||
        h - (double)steps * HSTV_TASK_PERIOD_S > 1e-9) {
        say(s, fmi2Error, "the communication step must be a multiple of 0.01 s");
        return fmi2Error;
    }
    for (k = 0; k < steps; k++) s->out = hstv_controller_step(&s->core, &s->m);
    s->time += h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    (void)c;
    return fmi2Error;
}

/* what this FMU does not offer: state saving, derivatives, asynchronous steps */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    (void)c;
    (void)st;
    return fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st)
{
    (void)c;
    (void)st;
    return fmi2Error;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    (void)c;
    (void)st;
    return fmi2Error;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n)
{
    (void)c;
    (void)st;
    (void)n;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n)
{
    (void)c;
    (void)st;
    (void)b;
    (void)n;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *st)
{
    (void)c;
    (void)b;
    (void)n;
    (void)st;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[])
{
    (void)c;
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)du;
    (void)dz;
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real v[])
{
    (void)c;
    (void)vr;
    (void)n;
    (void)order;
    (void)v;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[], fmi2Real v[])
{
    (void)c;
    (void)vr;
    (void)n;
    (void)order;
    (void)v;
    return fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    (void)c;
    (void)k;
    (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((instance_t *)c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    (void)c;
    (void)k;
    (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    (void)c;
    (void)k;
    (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    (void)c;
    (void)k;
    (void)v;
    return fmi2Discard;
}
