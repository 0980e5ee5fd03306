/* The C core as an FMI 3.0 co-simulation FMU (hstv-hil firmware fmu --fmi 3): the state and
 * its access are hstv_fmu_common.h's, as in hstv_fmi2.c; every 10 ms of a doStep is one
 * hstv_controller_step. The functions this FMU does not offer (model exchange, clocks,
 * states, derivatives, the other types) answer fmi3Error from hstv_fmi3_stubs.c, generated
 * from the standard's header. */
#include <stdlib.h>

#include "fmi3Functions.h"
#include "hstv_fmu_common.h"

typedef struct {
    hstv_fmu_t s;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    fmi3String name;
} instance_t;

static void say(instance_t *x, fmi3Status status, const char *message)
{
    if (x->log != NULL) x->log(x->env, status, "hstv", message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n,
                               const fmi3String categories[])
{
    (void)instance;
    (void)on;
    (void)n;
    (void)categories;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token,
                                         fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean event_mode,
                                         fmi3Boolean early_return,
                                         const fmi3ValueReference required[], size_t n,
                                         fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update)
{
    instance_t *x;
    (void)resources;
    (void)visible;
    (void)logging;
    (void)early_return;
    (void)required;
    (void)n;
    (void)update;
    if (event_mode || token == NULL || strcmp(token, HSTV_FMU_GUID) != 0) return NULL;
    x = (instance_t *)calloc(1, sizeof *x);
    if (x == NULL) return NULL;
    x->env = env;
    x->log = log;
    x->name = name;
    fmu_defaults(&x->s);
    return x;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tol_defined,
                                       fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stop_defined, fmi3Float64 stop)
{
    (void)tol_defined;
    (void)tol;
    (void)stop_defined;
    (void)stop;
    ((instance_t *)instance)->s.time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    instance_t *x = (instance_t *)instance;
    if (fmu_initialize(&x->s)) return fmi3OK;
    say(x, fmi3Error, "a parameter leaves the core invalid (gear count, law, map points)");
    return fmi3Error;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    (void)instance;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    (void)instance;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    fmu_defaults(&((instance_t *)instance)->s);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 v[], size_t nv)
{
    size_t i;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++)
        if (!fmu_get_real(&((instance_t *)instance)->s, vr[i], &v[i])) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nv)
{
    size_t i;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++)
        if (!fmu_set_real(&((instance_t *)instance)->s, vr[i], v[i])) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        fmi3Int32 v[], size_t nv)
{
    size_t i;
    int value;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++) {
        if (!fmu_get_int(&((instance_t *)instance)->s, vr[i], &value)) return fmi3Error;
        v[i] = value;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        const fmi3Int32 v[], size_t nv)
{
    size_t i;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++)
        if (!fmu_set_int(&((instance_t *)instance)->s, vr[i], v[i])) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Boolean v[], size_t nv)
{
    size_t i;
    int value;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++) {
        if (!fmu_get_bool(&((instance_t *)instance)->s, vr[i], &value)) return fmi3Error;
        v[i] = value != 0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Boolean v[], size_t nv)
{
    size_t i;
    if (nv != n) return fmi3Error;
    for (i = 0; i < n; i++)
        if (!fmu_set_bool(&((instance_t *)instance)->s, vr[i], v[i])) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean no_prior, fmi3Boolean *event, fmi3Boolean *terminate,
                      fmi3Boolean *early, fmi3Float64 *last)
{
    instance_t *x = (instance_t *)instance;
    (void)t;
    (void)no_prior;
    *event = *terminate = *early = fmi3False;
    if (!fmu_do_step(&x->s, h)) {
        say(x, fmi3Error, "the communication step must be a multiple of 0.01 s");
        return fmi3Error;
    }
    *last = x->s.time;
    return fmi3OK;
}
