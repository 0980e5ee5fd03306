/* The C core as an FMI 2.0 co-simulation FMU (hstv-hil firmware fmu): the state and its
 * access are hstv_fmu_common.h's, as in hstv_fmi3.c; every 10 ms of a doStep is one
 * hstv_controller_step. */
#include <stdlib.h>

#include "fmi2Functions.h"
#include "hstv_fmu_common.h"

typedef struct {
    hstv_fmu_t s;
    const fmi2CallbackFunctions *cb;
    fmi2String name;
} instance_t;

static void say(instance_t *x, fmi2Status status, const char *message)
{
    if (x->cb != NULL && x->cb->logger != NULL)
        x->cb->logger(x->cb->componentEnvironment, x->name, status, "hstv", message);
}

static hstv_fmu_t *state(fmi2Component c) { return &((instance_t *)c)->s; }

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
    instance_t *x;
    (void)location;
    (void)visible;
    (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, HSTV_FMU_GUID) != 0)
        return NULL;
    x = (instance_t *)calloc(1, sizeof *x);
    if (x == NULL) return NULL;
    x->cb = cb;
    x->name = name;
    fmu_defaults(&x->s);
    return x;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    (void)tol_defined;
    (void)tol;
    (void)stop_defined;
    (void)stop;
    state(c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    if (fmu_initialize(state(c))) return fmi2OK;
    say((instance_t *)c, fmi2Error, "a parameter leaves the core invalid (gear count, law, map points)");
    return fmi2Error;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    fmu_defaults(state(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!fmu_get_real(state(c), vr[i], &v[i])) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[])
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!fmu_set_real(state(c), vr[i], v[i])) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[])
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!fmu_get_int(state(c), vr[i], &v[i])) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[])
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!fmu_set_int(state(c), vr[i], v[i])) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[])
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!fmu_get_bool(state(c), vr[i], &v[i])) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[])
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!fmu_set_bool(state(c), vr[i], v[i])) return fmi2Error;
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
    (void)t;
    (void)no_prior;
    if (fmu_do_step(state(c), h)) return fmi2OK;
    say((instance_t *)c, fmi2Error, "the communication step must be a multiple of 0.01 s");
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = state(c)->time;
    return fmi2OK;
}
