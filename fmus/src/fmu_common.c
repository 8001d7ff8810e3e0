/* Shared FMI 2.0 / 3.0 instance logic (see fmu_common.h). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_common.h"

#define STATE_MAGIC 0x56534c31u   /* "VSL1": rejects foreign bytes in deserialisation */

/* Start values of every parameter and input, from the generated tables of either model
 * (vessel_vars.h), then the states from the initial-state parameters. */
void vessel_set_start_values(VesselModel *M)
{
    memset(M, 0, sizeof(*M));
#define SET_START(vr_, name_, field_, start_) M->field_ = (start_);
    VESSEL_PARAM_FLOAT64(SET_START)
    VESSEL_INPUT_FLOAT64(SET_START)
#undef SET_START
#define SET_START(vr_, name_, field_, start_, min_) M->field_ = (start_);
    VESSEL_PARAM_INT32(SET_START)
#undef SET_START
    vessel_init_states(M);
}

void inst_log(Instance *c, int status, const char *category, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    /* errors and warnings always reach the importer; other messages only with debug logging */
    if (!c || !c->emit || (status == ST_OK && !c->logging_on)) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
    c->emit(c, status, category, msg);
}

Instance *inst_new(const char *name, const char *token, int is_cosim, int logging_on,
                   EmitFn emit, const void *callbacks, void *env, void (*log_fn)(void))
{
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return 0;
    c->name = (char *)malloc(strlen(name ? name : "vessel") + 1);
    if (!c->name) { free(c); return 0; }
    strcpy(c->name, name ? name : "vessel");
    c->is_cosim = is_cosim;
    c->logging_on = logging_on;
    c->emit = emit;
    c->callbacks = callbacks;
    c->env = env;
    c->log_fn = log_fn;
    if (token && strcmp(token, VESSEL_INSTANTIATION_TOKEN) != 0) {
        inst_log(c, ST_ERROR, "logStatusError",
                 "instantiation token %s does not match this FMU's %s (%s)", token,
                 VESSEL_INSTANTIATION_TOKEN, VESSEL_MODEL_IDENTIFIER);
        inst_free(c);
        return 0;
    }
    vessel_set_start_values(&c->model);
    c->mode = MODE_INSTANTIATED;
    return c;
}

void inst_free(Instance *c)
{
    if (!c) return;
    free(c->name);
    free(c);
}

int inst_reset(Instance *c)
{
    vessel_set_start_values(&c->model);
    c->mode = MODE_INSTANTIATED;
    return ST_OK;
}

static int before_init_end(const Instance *c)
{
    return c->mode == MODE_INSTANTIATED || c->mode == MODE_INITIALIZATION;
}

int inst_get_float64(Instance *c, unsigned vr, double *value)
{
    VesselModel *M = &c->model;
    switch (vr) {
#define GET_FIELD(vr_, name_, field_, start_) case vr_: *value = M->field_; return ST_OK;
    VESSEL_PARAM_FLOAT64(GET_FIELD)
    VESSEL_INPUT_FLOAT64(GET_FIELD)
#undef GET_FIELD
#define GET_STATE(vr_, name_, index_) case vr_: *value = M->x[index_]; return ST_OK;
    VESSEL_STATE_FLOAT64(GET_STATE)
#undef GET_STATE
#ifdef VESSEL_VR_time
    case VESSEL_VR_time: *value = M->time; return ST_OK;
#endif
    default: break;
    }
    {
        VesselAux A;
        vessel_aux(M, &A);
        switch (vr) {
#define GET_AUX(vr_, name_, expr_) case vr_: *value = A.expr_; return ST_OK;
        VESSEL_AUX_FLOAT64(GET_AUX)
#undef GET_AUX
        default: break;
        }
    }
    inst_log(c, ST_ERROR, "logStatusError", "get: unknown Float64/Real value reference %u", vr);
    return ST_ERROR;
}

int inst_set_float64(Instance *c, unsigned vr, double value)
{
    VesselModel *M = &c->model;
    if (c->mode == MODE_TERMINATED) {
        inst_log(c, ST_ERROR, "logStatusError", "set: value reference %u after terminate", vr);
        return ST_ERROR;
    }
    switch (vr) {
#define SET_PARAM(vr_, name_, field_, start_) case vr_: \
        if (!before_init_end(c)) { \
            inst_log(c, ST_ERROR, "logStatusError", \
                     "parameter %s is fixed: set it before initialisation ends", name_); \
            return ST_ERROR; } \
        M->field_ = value; \
        vessel_init_states(M);   /* the states follow u0..psi0 until initialisation ends */ \
        return ST_OK;
    VESSEL_PARAM_FLOAT64(SET_PARAM)
#undef SET_PARAM
#define SET_INPUT(vr_, name_, field_, start_) case vr_: M->field_ = value; return ST_OK;
    VESSEL_INPUT_FLOAT64(SET_INPUT)
#undef SET_INPUT
    default: break;
    }
    inst_log(c, ST_ERROR, "logStatusError",
             "set: value reference %u is not a Float64/Real parameter or input", vr);
    return ST_ERROR;
}

int inst_get_int32(Instance *c, unsigned vr, int *value)
{
    VesselModel *M = &c->model;
    switch (vr) {
#define GET_FIELD(vr_, name_, field_, start_, min_) case vr_: *value = M->field_; return ST_OK;
    VESSEL_PARAM_INT32(GET_FIELD)
#undef GET_FIELD
    default: break;
    }
    inst_log(c, ST_ERROR, "logStatusError", "get: unknown Int32/Integer value reference %u", vr);
    return ST_ERROR;
}

int inst_set_int32(Instance *c, unsigned vr, int value)
{
    VesselModel *M = &c->model;
    switch (vr) {
#define SET_PARAM(vr_, name_, field_, start_, min_) case vr_: \
        if (!before_init_end(c)) { \
            inst_log(c, ST_ERROR, "logStatusError", \
                     "parameter %s is fixed: set it before initialisation ends", name_); \
            return ST_ERROR; } \
        if (value < (min_)) { \
            inst_log(c, ST_ERROR, "logStatusError", "%s = %d: must be >= %d", name_, value, (min_)); \
            return ST_ERROR; } \
        M->field_ = value; return ST_OK;
    VESSEL_PARAM_INT32(SET_PARAM)
#undef SET_PARAM
    default: break;
    }
    inst_log(c, ST_ERROR, "logStatusError",
             "set: value reference %u is not an Int32/Integer parameter", vr);
    return ST_ERROR;
}

int inst_no_variables(Instance *c, const char *function, size_t nvr)
{
    if (nvr == 0) return ST_OK;
    inst_log(c, ST_ERROR, "logStatusError", "%s: this FMU has no variables of that type", function);
    return ST_ERROR;
}

int inst_enter_initialization(Instance *c, double start_time)
{
    if (c->mode != MODE_INSTANTIATED) {
        inst_log(c, ST_ERROR, "logStatusError", "enter initialization mode: wrong state");
        return ST_ERROR;
    }
    c->model.time = start_time;
    c->mode = MODE_INITIALIZATION;
    return ST_OK;
}

int inst_exit_initialization(Instance *c)
{
    const char *problem;
    if (c->mode != MODE_INITIALIZATION) {
        inst_log(c, ST_ERROR, "logStatusError", "exit initialization mode: wrong state");
        return ST_ERROR;
    }
    problem = vessel_check_params(&c->model);
    if (problem) {
        inst_log(c, ST_ERROR, "logStatusError", "%s", problem);
        return ST_ERROR;
    }
    vessel_initialize(&c->model);
    c->mode = c->is_cosim ? MODE_STEP : MODE_EVENT;
    return ST_OK;
}

int inst_terminate(Instance *c)
{
    c->mode = MODE_TERMINATED;
    return ST_OK;
}

int inst_do_step(Instance *c, double t, double h)
{
    int bad;
#define STATE_NAME(vr_, name_, index_) [index_] = name_,
    static const char *names[VESSEL_NX] = {VESSEL_STATE_FLOAT64(STATE_NAME)};
#undef STATE_NAME
    if (c->mode != MODE_STEP) {
        inst_log(c, ST_ERROR, "logStatusError", "doStep: not in step mode (initialise first)");
        return ST_ERROR;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        inst_log(c, ST_ERROR, "logStatusError",
                 "doStep at t = %g s: step size %g s must be positive and finite", t, h);
        return ST_ERROR;
    }
    if (!isfinite(t)) {
        inst_log(c, ST_ERROR, "logStatusError", "doStep: communication point %g is not finite", t);
        return ST_ERROR;
    }
    /* the model time follows the master's communication points exactly */
    c->model.time = t;
    bad = vessel_step(&c->model, h);
    if (bad) {
        inst_log(c, ST_ERROR, "logStatusError",
                 "doStep from t = %g s over %g s: state %s became non-finite (inputs or "
                 "parameters out of range?); the state before the step is kept",
                 t, h, names[bad - 1]);
        return ST_ERROR;
    }
    c->model.time = t + h;
    return ST_OK;
}

int inst_set_time(Instance *c, double t)
{
    c->model.time = t;
    return ST_OK;
}

static int check_nx(Instance *c, const char *what, size_t nx)
{
    if (nx == VESSEL_NX) return ST_OK;
    inst_log(c, ST_ERROR, "logStatusError", "%s: %u states requested, the model has %d",
             what, (unsigned)nx, VESSEL_NX);
    return ST_ERROR;
}

int inst_set_states(Instance *c, const double *x, size_t nx)
{
    if (check_nx(c, "set continuous states", nx)) return ST_ERROR;
    memcpy(c->model.x, x, sizeof(c->model.x));
    return ST_OK;
}

int inst_get_states(Instance *c, double *x, size_t nx)
{
    if (check_nx(c, "get continuous states", nx)) return ST_ERROR;
    memcpy(x, c->model.x, sizeof(c->model.x));
    return ST_OK;
}

int inst_get_derivatives(Instance *c, double *dx, size_t nx)
{
    if (check_nx(c, "get derivatives", nx)) return ST_ERROR;
    vessel_model_derivatives(&c->model, dx);
    return ST_OK;
}

int inst_get_nominals(Instance *c, double *x, size_t nx)
{
    if (check_nx(c, "get nominals", nx)) return ST_ERROR;
    vessel_state_nominals(x);
    return ST_OK;
}

int inst_check_event_indicators(Instance *c, size_t ni)
{
    if (ni == 0) return ST_OK;
    inst_log(c, ST_ERROR, "logStatusError", "the model has no event indicators");
    return ST_ERROR;
}

int inst_get_fmu_state(Instance *c, void **state)
{
    FMUState *s = (FMUState *)*state;
    if (!s) {
        s = (FMUState *)calloc(1, sizeof(FMUState));
        if (!s) {
            inst_log(c, ST_ERROR, "logStatusError", "get FMU state: out of memory");
            return ST_ERROR;
        }
    }
    s->magic = STATE_MAGIC;
    s->size = (unsigned)sizeof(FMUState);
    s->model = c->model;
    s->mode = c->mode;
    *state = s;
    return ST_OK;
}

int inst_set_fmu_state(Instance *c, const void *state)
{
    const FMUState *s = (const FMUState *)state;
    if (!s || s->magic != STATE_MAGIC || s->size != sizeof(FMUState)) {
        inst_log(c, ST_ERROR, "logStatusError", "set FMU state: not a state of this FMU");
        return ST_ERROR;
    }
    c->model = s->model;
    c->mode = s->mode;
    return ST_OK;
}

int inst_free_fmu_state(Instance *c, void **state)
{
    (void)c;
    if (state && *state) {
        free(*state);
        *state = 0;
    }
    return ST_OK;
}

size_t inst_serialized_size(void) { return sizeof(FMUState); }

int inst_serialize(Instance *c, const void *state, char *buffer, size_t size)
{
    if (!state || size < sizeof(FMUState)) {
        inst_log(c, ST_ERROR, "logStatusError", "serialize FMU state: buffer too small");
        return ST_ERROR;
    }
    memcpy(buffer, state, sizeof(FMUState));
    return ST_OK;
}

int inst_deserialize(Instance *c, const char *buffer, size_t size, void **state)
{
    FMUState tmp;
    if (size != sizeof(FMUState)) {
        inst_log(c, ST_ERROR, "logStatusError",
                 "deserialize FMU state: %u bytes, expected %u (another FMU or build?)",
                 (unsigned)size, (unsigned)sizeof(FMUState));
        return ST_ERROR;
    }
    memcpy(&tmp, buffer, sizeof(tmp));
    if (tmp.magic != STATE_MAGIC || tmp.size != sizeof(FMUState)) {
        inst_log(c, ST_ERROR, "logStatusError", "deserialize FMU state: not a state of this FMU");
        return ST_ERROR;
    }
    if (!*state) {
        *state = calloc(1, sizeof(FMUState));
        if (!*state) return ST_ERROR;
    }
    memcpy(*state, &tmp, sizeof(tmp));
    return ST_OK;
}

void fmu_escape_percent(const char *msg, char *out, size_t size)
{
    size_t i, j = 0;
    for (i = 0; msg[i] && j + 2 < size; i++) {
        if (msg[i] == '%') out[j++] = '%';
        out[j++] = msg[i];
    }
    out[j] = 0;
}
