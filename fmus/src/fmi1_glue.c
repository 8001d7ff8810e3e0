/* FMI 1.0 co-simulation API (stand-alone) over fmu_common.
 *
 * FMI 1.0 differs from 2.0 in three ways that matter here: every function name is prefixed with
 * the model identifier (fmiDoStep is exported as <modelIdentifier>_fmiDoStep), the callback
 * structure is passed by value to fmiInstantiateSlave (so it is copied), and initialisation is
 * one call, fmiInitializeSlave, instead of the enter/exit pair. Everything else (variable access
 * by value reference, the step with its checks, logging) is the shared instance logic.
 *
 * The model identifier comes from the generated header vessel_vars.h as the bare token
 * VESSEL_MODEL_IDENTIFIER_TOKEN. FMI 1.0 co-simulation has no FMU-state functions. */
#include <stdlib.h>
#include <string.h>
#include "fmi1Functions.h"
#include "fmu_common.h"

#ifndef VESSEL_MODEL_IDENTIFIER_TOKEN
#error "vessel_vars.h must define VESSEL_MODEL_IDENTIFIER_TOKEN for the FMI 1.0 glue"
#endif

#if defined(_WIN32)
#define FMI1_EXPORT __declspec(dllexport)
#else
#define FMI1_EXPORT __attribute__((visibility("default")))
#endif

#define FMI1_PASTE2(a, b) a##_##b
#define FMI1_PASTE(a, b) FMI1_PASTE2(a, b)
/* FMI1(fmiDoStep) -> vessel_nonlinear_fmi1_fmiDoStep */
#define FMI1(name) FMI1_PASTE(VESSEL_MODEL_IDENTIFIER_TOKEN, name)

#define INST(c) ((Instance *)(c))

static void emit1(Instance *c, int status, const char *category, const char *msg)
{
    const fmi1CallbackFunctions *f = (const fmi1CallbackFunctions *)c->callbacks;
    char safe[1024];
    if (!f || !f->logger) return;
    fmu_escape_percent(msg, safe, sizeof(safe));
    f->logger((fmi1Component)c, c->name, (fmi1Status)status, category, safe);
}

FMI1_EXPORT const char *FMI1(fmiGetTypesPlatform)(void) { return "standard32"; }
FMI1_EXPORT const char *FMI1(fmiGetVersion)(void) { return "1.0"; }

FMI1_EXPORT fmi1Status FMI1(fmiSetDebugLogging)(fmi1Component c, fmi1Boolean loggingOn)
{
    INST(c)->logging_on = loggingOn;
    return fmi1OK;
}

FMI1_EXPORT fmi1Component FMI1(fmiInstantiateSlave)(fmi1String instanceName, fmi1String fmuGUID,
                                                    fmi1String fmuLocation, fmi1String mimeType,
                                                    fmi1Real timeout, fmi1Boolean visible,
                                                    fmi1Boolean interactive,
                                                    fmi1CallbackFunctions functions,
                                                    fmi1Boolean loggingOn)
{
    /* the structure arrives by value: keep a copy for the instance's lifetime */
    fmi1CallbackFunctions *copy = (fmi1CallbackFunctions *)malloc(sizeof(*copy));
    Instance *c;
    (void)fmuLocation; (void)mimeType; (void)timeout; (void)visible; (void)interactive;
    if (!copy) return 0;
    *copy = functions;
    c = inst_new(instanceName, fmuGUID, 1, loggingOn, emit1, copy, 0, 0);
    if (!c) free(copy);
    return (fmi1Component)c;
}

FMI1_EXPORT void FMI1(fmiFreeSlaveInstance)(fmi1Component c)
{
    void *copy;
    if (!c) return;
    copy = (void *)INST(c)->callbacks;
    inst_free(INST(c));
    free(copy);
}

FMI1_EXPORT fmi1Status FMI1(fmiInitializeSlave)(fmi1Component c, fmi1Real tStart,
                                                fmi1Boolean stopTimeDefined, fmi1Real tStop)
{
    int s;
    (void)stopTimeDefined; (void)tStop;
    s = inst_enter_initialization(INST(c), tStart);
    if (s > ST_WARNING) return (fmi1Status)s;
    return (fmi1Status)inst_exit_initialization(INST(c));
}

FMI1_EXPORT fmi1Status FMI1(fmiTerminateSlave)(fmi1Component c)
{
    return (fmi1Status)inst_terminate(INST(c));
}

FMI1_EXPORT fmi1Status FMI1(fmiResetSlave)(fmi1Component c)
{
    return (fmi1Status)inst_reset(INST(c));
}

FMI1_EXPORT fmi1Status FMI1(fmiGetReal)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                        fmi1Real value[])
{
    size_t i;
    for (i = 0; i < nvr; i++)
        if (inst_get_float64(INST(c), vr[i], &value[i])) return fmi1Error;
    return fmi1OK;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetInteger)(fmi1Component c, const fmi1ValueReference vr[],
                                           size_t nvr, fmi1Integer value[])
{
    size_t i;
    for (i = 0; i < nvr; i++)
        if (inst_get_int32(INST(c), vr[i], &value[i])) return fmi1Error;
    return fmi1OK;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetBoolean)(fmi1Component c, const fmi1ValueReference vr[],
                                           size_t nvr, fmi1Boolean value[])
{
    (void)vr; (void)value;
    return (fmi1Status)inst_no_variables(INST(c), "fmiGetBoolean", nvr);
}

FMI1_EXPORT fmi1Status FMI1(fmiGetString)(fmi1Component c, const fmi1ValueReference vr[],
                                          size_t nvr, fmi1String value[])
{
    (void)vr; (void)value;
    return (fmi1Status)inst_no_variables(INST(c), "fmiGetString", nvr);
}

FMI1_EXPORT fmi1Status FMI1(fmiSetReal)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                        const fmi1Real value[])
{
    size_t i;
    for (i = 0; i < nvr; i++)
        if (inst_set_float64(INST(c), vr[i], value[i])) return fmi1Error;
    return fmi1OK;
}

FMI1_EXPORT fmi1Status FMI1(fmiSetInteger)(fmi1Component c, const fmi1ValueReference vr[],
                                           size_t nvr, const fmi1Integer value[])
{
    size_t i;
    for (i = 0; i < nvr; i++)
        if (inst_set_int32(INST(c), vr[i], value[i])) return fmi1Error;
    return fmi1OK;
}

FMI1_EXPORT fmi1Status FMI1(fmiSetBoolean)(fmi1Component c, const fmi1ValueReference vr[],
                                           size_t nvr, const fmi1Boolean value[])
{
    (void)vr; (void)value;
    return (fmi1Status)inst_no_variables(INST(c), "fmiSetBoolean", nvr);
}

FMI1_EXPORT fmi1Status FMI1(fmiSetString)(fmi1Component c, const fmi1ValueReference vr[],
                                          size_t nvr, const fmi1String value[])
{
    (void)vr; (void)value;
    return (fmi1Status)inst_no_variables(INST(c), "fmiSetString", nvr);
}

FMI1_EXPORT fmi1Status FMI1(fmiSetRealInputDerivatives)(fmi1Component c,
                                                        const fmi1ValueReference vr[], size_t nvr,
                                                        const fmi1Integer order[],
                                                        const fmi1Real value[])
{
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi1OK;
    inst_log(INST(c), ST_ERROR, "logStatusError",
             "inputs are held constant over a step; input derivatives are not supported");
    return fmi1Error;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetRealOutputDerivatives)(fmi1Component c,
                                                         const fmi1ValueReference vr[], size_t nvr,
                                                         const fmi1Integer order[],
                                                         fmi1Real value[])
{
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi1OK;
    inst_log(INST(c), ST_ERROR, "logStatusError", "output derivatives are not provided");
    return fmi1Error;
}

FMI1_EXPORT fmi1Status FMI1(fmiCancelStep)(fmi1Component c)
{
    inst_log(INST(c), ST_ERROR, "logStatusError", "doStep is synchronous; nothing to cancel");
    return fmi1Error;
}

FMI1_EXPORT fmi1Status FMI1(fmiDoStep)(fmi1Component c, fmi1Real currentCommunicationPoint,
                                       fmi1Real communicationStepSize, fmi1Boolean newStep)
{
    (void)newStep;
    return (fmi1Status)inst_do_step(INST(c), currentCommunicationPoint, communicationStepSize);
}

FMI1_EXPORT fmi1Status FMI1(fmiGetStatus)(fmi1Component c, const fmi1StatusKind s,
                                          fmi1Status *value)
{
    (void)c; (void)s; (void)value;
    return fmi1Discard;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetRealStatus)(fmi1Component c, const fmi1StatusKind s,
                                              fmi1Real *value)
{
    if (s == fmi1LastSuccessfulTime) {
        *value = INST(c)->model.time;
        return fmi1OK;
    }
    return fmi1Discard;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetIntegerStatus)(fmi1Component c, const fmi1StatusKind s,
                                                 fmi1Integer *value)
{
    (void)c; (void)s; (void)value;
    return fmi1Discard;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetBooleanStatus)(fmi1Component c, const fmi1StatusKind s,
                                                 fmi1Boolean *value)
{
    (void)c; (void)s; (void)value;
    return fmi1Discard;
}

FMI1_EXPORT fmi1Status FMI1(fmiGetStringStatus)(fmi1Component c, const fmi1StatusKind s,
                                                fmi1String *value)
{
    (void)c; (void)s; (void)value;
    return fmi1Discard;
}
