/* FMI 1.0 API over fmu_core: model exchange, or co-simulation (stand-alone) with FMI1_CS defined.
 *
 * FMI 1.0 prefixes every function with the model identifier (model_vars.h's MODEL_IDENTIFIER
 * token), passes the callback structure by value (copied here), has no modes (a discrete input
 * may be set at any time and the importer calls fmiEventUpdate) and initialises in one call. */
#include <stdlib.h>
#include <string.h>
#include "fmi1Functions.h"
#include "fmu_core.h"

#if defined(_WIN32)
#define FMI1_EXPORT __declspec(dllexport)
#else
#define FMI1_EXPORT __attribute__((visibility("default")))
#endif
#define FMI1_PASTE2(a, b) a##_##b
#define FMI1_PASTE(a, b) FMI1_PASTE2(a, b)
#define FMI1(name) FMI1_PASTE(MODEL_IDENTIFIER, name)
#define INST(c) ((Instance *)(c))

static void emit1(Instance *c, int status, const char *category, const char *msg)
{
    const fmi1CallbackFunctions *f = (const fmi1CallbackFunctions *)c->callbacks;
    char safe[1024];
    size_t j = 0;
    if (!f || !f->logger) return;
    for (; *msg && j + 2 < sizeof(safe); msg++) {
        safe[j++] = *msg;
        if (*msg == '%') safe[j++] = '%';
    }
    safe[j] = 0;
    f->logger((fmi1Component)c, c->name, (fmi1Status)status, category, safe);
}

static Instance *instantiate(fmi1String name, fmi1String guid, fmi1CallbackFunctions functions,
                             fmi1Boolean loggingOn, int is_cosim)
{
    fmi1CallbackFunctions *copy = (fmi1CallbackFunctions *)malloc(sizeof(*copy));
    Instance *c;
    if (!copy) return NULL;
    *copy = functions;
    c = core_new(name, guid, is_cosim, loggingOn, emit1, copy, 0, 0);
    if (!c) free(copy);
    return c;
}

static void release(fmi1Component c)
{
    void *cb;
    if (!c) return;
    cb = (void *)INST(c)->callbacks;
    core_free(INST(c));
    free(cb);
}

FMI1_EXPORT const char *FMI1(fmiGetVersion)(void) { return "1.0"; }

FMI1_EXPORT fmi1Status FMI1(fmiSetDebugLogging)(fmi1Component c, fmi1Boolean loggingOn)
{
    INST(c)->logging_on = loggingOn;
    return fmi1OK;
}

#define GETSET(T, CT, VT) \
    FMI1_EXPORT fmi1Status FMI1(fmiGet##T)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, CT value[]) \
    { return (fmi1Status)core_get(INST(c), "fmiGet" #T, VT, sizeof(CT), vr, nvr, value, nvr); } \
    FMI1_EXPORT fmi1Status FMI1(fmiSet##T)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, \
                                           const CT value[]) \
    { return (fmi1Status)core_set(INST(c), "fmiSet" #T, VT, sizeof(CT), vr, nvr, value, nvr); }

GETSET(Real, fmi1Real, VT_FLOAT64)
GETSET(Integer, fmi1Integer, VT_INT32)
GETSET(Boolean, fmi1Boolean, VT_BOOL)

FMI1_EXPORT fmi1Status FMI1(fmiGetString)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                          fmi1String value[])
{
    return (fmi1Status)core_get_strings(INST(c), vr, nvr, value);
}

FMI1_EXPORT fmi1Status FMI1(fmiSetString)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                          const fmi1String value[])
{
    return (fmi1Status)core_set_strings(INST(c), vr, nvr, value);
}

static fmi1Status unsupported(fmi1Component c, const char *what)
{
    core_log(INST(c), ST_ERROR, "logStatusError", "%s is not supported by this FMU", what);
    return fmi1Error;
}

#ifndef FMI1_CS
/* -- model exchange ------------------------------------------------------------------------------- */
static void fill(Instance *c, fmi1EventInfo *info)
{
    info->iterationConverged = fmi1True;
    info->stateValueReferencesChanged = fmi1False;
    info->stateValuesChanged = c->values_changed ? fmi1True : fmi1False;
    info->terminateSimulation = c->terminate ? fmi1True : fmi1False;
    info->upcomingTimeEvent = c->has_next_time ? fmi1True : fmi1False;
    info->nextEventTime = c->next_time;
}

FMI1_EXPORT const char *FMI1(fmiGetModelTypesPlatform)(void) { return "standard32"; }

FMI1_EXPORT fmi1Component FMI1(fmiInstantiateModel)(fmi1String instanceName, fmi1String GUID,
                                                    fmi1CallbackFunctions functions, fmi1Boolean loggingOn)
{
    return (fmi1Component)instantiate(instanceName, GUID, functions, loggingOn, 0);
}

FMI1_EXPORT void FMI1(fmiFreeModelInstance)(fmi1Component c) { release(c); }

FMI1_EXPORT fmi1Status FMI1(fmiSetTime)(fmi1Component c, fmi1Real time)
{ return (fmi1Status)core_set_time(INST(c), time); }
FMI1_EXPORT fmi1Status FMI1(fmiSetContinuousStates)(fmi1Component c, const fmi1Real x[], size_t nx)
{ return (fmi1Status)core_set_states(INST(c), x, nx); }

FMI1_EXPORT fmi1Status FMI1(fmiCompletedIntegratorStep)(fmi1Component c, fmi1Boolean *callEventUpdate)
{
    (void)c;
    *callEventUpdate = fmi1False;
    return fmi1OK;
}

FMI1_EXPORT fmi1Status FMI1(fmiInitialize)(fmi1Component c, fmi1Boolean toleranceControlled,
                                           fmi1Real relativeTolerance, fmi1EventInfo *eventInfo)
{
    Instance *i = INST(c);
    int s;
    (void)toleranceControlled; (void)relativeTolerance;
    s = core_enter_init(i, i->time);
    if (s == ST_OK) s = core_exit_init(i);
    fill(i, eventInfo);
    return (fmi1Status)s;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetDerivatives)(fmi1Component c, fmi1Real dx[], size_t nx)
{ return (fmi1Status)core_get_derivatives(INST(c), dx, nx); }
FMI1_EXPORT fmi1Status FMI1(fmiGetEventIndicators)(fmi1Component c, fmi1Real z[], size_t nz)
{ return (fmi1Status)core_get_indicators(INST(c), z, nz); }

FMI1_EXPORT fmi1Status FMI1(fmiEventUpdate)(fmi1Component c, fmi1Boolean intermediateResults,
                                            fmi1EventInfo *eventInfo)
{
    (void)intermediateResults;
    core_event_update(INST(c));
    fill(INST(c), eventInfo);
    return fmi1OK;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetContinuousStates)(fmi1Component c, fmi1Real x[], size_t nx)
{ return (fmi1Status)core_get_states(INST(c), x, nx); }
FMI1_EXPORT fmi1Status FMI1(fmiGetNominalContinuousStates)(fmi1Component c, fmi1Real x[], size_t nx)
{ return (fmi1Status)core_get_nominals(INST(c), x, nx); }
FMI1_EXPORT fmi1Status FMI1(fmiGetStateValueReferences)(fmi1Component c, fmi1ValueReference vrx[], size_t nx)
{ (void)vrx; (void)nx; return unsupported(c, "fmiGetStateValueReferences"); }
FMI1_EXPORT fmi1Status FMI1(fmiTerminate)(fmi1Component c) { INST(c)->mode = MODE_TERMINATED; return fmi1OK; }

#else
/* -- co-simulation ------------------------------------------------------------------------------------ */
FMI1_EXPORT const char *FMI1(fmiGetTypesPlatform)(void) { return "standard32"; }

FMI1_EXPORT fmi1Component FMI1(fmiInstantiateSlave)(fmi1String instanceName, fmi1String fmuGUID,
                                                    fmi1String fmuLocation, fmi1String mimeType, fmi1Real timeout,
                                                    fmi1Boolean visible, fmi1Boolean interactive,
                                                    fmi1CallbackFunctions functions, fmi1Boolean loggingOn)
{
    (void)fmuLocation; (void)mimeType; (void)timeout; (void)visible; (void)interactive;
    return (fmi1Component)instantiate(instanceName, fmuGUID, functions, loggingOn, 1);
}

FMI1_EXPORT fmi1Status FMI1(fmiInitializeSlave)(fmi1Component c, fmi1Real tStart, fmi1Boolean StopTimeDefined,
                                                fmi1Real tStop)
{
    int s;
    (void)StopTimeDefined; (void)tStop;
    s = core_enter_init(INST(c), tStart);
    return (fmi1Status)(s == ST_OK ? core_exit_init(INST(c)) : s);
}

FMI1_EXPORT fmi1Status FMI1(fmiTerminateSlave)(fmi1Component c) { INST(c)->mode = MODE_TERMINATED; return fmi1OK; }
FMI1_EXPORT fmi1Status FMI1(fmiResetSlave)(fmi1Component c) { return (fmi1Status)core_reset(INST(c)); }
FMI1_EXPORT void FMI1(fmiFreeSlaveInstance)(fmi1Component c) { release(c); }

FMI1_EXPORT fmi1Status FMI1(fmiSetRealInputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                                        const fmi1Integer order[], const fmi1Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; return unsupported(c, "fmiSetRealInputDerivatives"); }
FMI1_EXPORT fmi1Status FMI1(fmiGetRealOutputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                                         const fmi1Integer order[], fmi1Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; return unsupported(c, "fmiGetRealOutputDerivatives"); }
FMI1_EXPORT fmi1Status FMI1(fmiCancelStep)(fmi1Component c) { return unsupported(c, "fmiCancelStep"); }

FMI1_EXPORT fmi1Status FMI1(fmiDoStep)(fmi1Component c, fmi1Real t, fmi1Real h, fmi1Boolean newStep)
{
    int terminated, s;
    (void)newStep;
    s = core_do_step(INST(c), t, h, &terminated);
    if (s == ST_OK && terminated) {
        core_log(INST(c), ST_ERROR, "logStatusError", "the model asked to terminate at t = %g (FMI 1.0 "
                 "co-simulation cannot say so)", INST(c)->last_time);
        return fmi1Error;
    }
    return (fmi1Status)s;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Status *value)
{ (void)s; (void)value; return unsupported(c, "fmiGetStatus"); }
FMI1_EXPORT fmi1Status FMI1(fmiGetRealStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Real *value)
{ (void)s; (void)value; return unsupported(c, "fmiGetRealStatus"); }
FMI1_EXPORT fmi1Status FMI1(fmiGetIntegerStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Integer *value)
{ (void)s; (void)value; return unsupported(c, "fmiGetIntegerStatus"); }
FMI1_EXPORT fmi1Status FMI1(fmiGetBooleanStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Boolean *value)
{ (void)s; (void)value; return unsupported(c, "fmiGetBooleanStatus"); }
FMI1_EXPORT fmi1Status FMI1(fmiGetStringStatus)(fmi1Component c, const fmi1StatusKind s, fmi1String *value)
{ (void)s; (void)value; return unsupported(c, "fmiGetStringStatus"); }
#endif
