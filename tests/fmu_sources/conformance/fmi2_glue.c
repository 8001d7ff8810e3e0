/* FMI 2.0 API (model exchange and co-simulation in one binary) over fmu_core. */
#include <string.h>
#include "fmi2Functions.h"
#include "fmu_core.h"

#define INST(c) ((Instance *)(c))

static void escape_percent(const char *msg, char *out, size_t size)
{
    size_t j = 0;
    for (; *msg && j + 2 < size; msg++) {
        out[j++] = *msg;
        if (*msg == '%') out[j++] = '%';
    }
    out[j] = 0;
}

static void emit2(Instance *c, int status, const char *category, const char *msg)
{
    const fmi2CallbackFunctions *f = (const fmi2CallbackFunctions *)c->callbacks;
    char safe[1024];
    if (!f || !f->logger) return;
    escape_percent(msg, safe, sizeof(safe));
    f->logger(f->componentEnvironment, c->name, (fmi2Status)status, category, safe);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories; (void)categories;
    INST(c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation; (void)visible;
    return core_new(instanceName, fmuGUID, fmuType == fmi2CoSimulation, loggingOn, emit2, functions, 0, 0);
}

void fmi2FreeInstance(fmi2Component c) { core_free(INST(c)); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    INST(c)->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return (fmi2Status)core_enter_init(INST(c), INST(c)->time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return (fmi2Status)core_exit_init(INST(c)); }

fmi2Status fmi2Terminate(fmi2Component c) { INST(c)->mode = MODE_TERMINATED; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)core_reset(INST(c)); }

#define GETSET(T, CT, VT) \
    fmi2Status fmi2Get##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, CT value[]) \
    { return (fmi2Status)core_get(INST(c), "fmi2Get" #T, VT, sizeof(CT), vr, nvr, value, nvr); } \
    fmi2Status fmi2Set##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const CT value[]) \
    { return (fmi2Status)core_set(INST(c), "fmi2Set" #T, VT, sizeof(CT), vr, nvr, value, nvr); }

GETSET(Real, fmi2Real, VT_FLOAT64)
GETSET(Integer, fmi2Integer, VT_INT32)
GETSET(Boolean, fmi2Boolean, VT_BOOL)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return (fmi2Status)core_get_strings(INST(c), vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    return (fmi2Status)core_set_strings(INST(c), vr, nvr, value);
}

static fmi2Status unsupported(fmi2Component c, const char *what)
{
    core_log(INST(c), ST_ERROR, "logStatusError", "%s is not supported by this FMU", what);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ (void)s; (void)n; return unsupported(c, "fmi2SerializedFMUstateSize"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; return unsupported(c, "fmi2SerializeFMUstate"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)s; (void)b; (void)n; return unsupported(c, "fmi2DeSerializeFMUstate"); }

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { INST(c)->mode = MODE_EVENT; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    Instance *i = INST(c);
    if (i->mode != MODE_EVENT) {
        core_log(i, ST_ERROR, "logStatusError", "fmi2NewDiscreteStates outside event mode");
        return fmi2Error;
    }
    core_event_update(i);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = i->terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = i->values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = i->has_next_time ? fmi2True : fmi2False;
    info->nextEventTime = i->next_time;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { INST(c)->mode = MODE_CT; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)c; (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { return (fmi2Status)core_set_time(INST(c), t); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{ return (fmi2Status)core_set_states(INST(c), x, nx); }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{ return (fmi2Status)core_get_derivatives(INST(c), dx, nx); }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{ return (fmi2Status)core_get_indicators(INST(c), z, nz); }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{ return (fmi2Status)core_get_states(INST(c), x, nx); }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{ return (fmi2Status)core_get_nominals(INST(c), x, nx); }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; return unsupported(c, "fmi2SetRealInputDerivatives"); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{ (void)vr; (void)nvr; (void)order; (void)value; return unsupported(c, "fmi2GetRealOutputDerivatives"); }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    int terminated, s;
    (void)noSetFMUStatePriorToCurrentPoint;
    s = core_do_step(INST(c), t, h, &terminated);
    if (s != ST_OK) return (fmi2Status)s;
    if (terminated) {
        core_log(INST(c), ST_DISCARD, "logStatusDiscard", "the model asked to terminate at t = %g",
                 INST(c)->last_time);
        return fmi2Discard;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ (void)s; (void)value; return unsupported(c, "fmi2GetStatus"); }

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus of this kind");
    *value = INST(c)->last_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{ (void)s; (void)value; return unsupported(c, "fmi2GetIntegerStatus"); }

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (s != fmi2Terminated) return unsupported(c, "fmi2GetBooleanStatus of this kind");
    *value = INST(c)->terminate ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{ (void)s; (void)value; return unsupported(c, "fmi2GetStringStatus"); }
