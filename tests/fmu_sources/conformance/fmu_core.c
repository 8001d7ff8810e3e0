/* The shared core of the conformance test FMUs: see fmu_core.h. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmu_core.h"

#ifndef CS_STEP
#define CS_STEP 1e-3          /* the co-simulation step's internal RK4 step, s */
#endif
#define NX (N_STATES > 0 ? N_STATES : 1)
#define NZ (N_INDICATORS > 0 ? N_INDICATORS : 1)

static const char *TYPE_NAMES[] = {"Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                                   "UInt32", "Int64", "UInt64", "Boolean", "String", "Binary"};

void core_log(Instance *c, int status, const char *category, const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    if (!c || !c->emit || (status == ST_OK && !c->logging_on)) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
    c->emit(c, status, category, msg);
}

static void free_dynamic(Instance *c)
{
    size_t i, k;
    for (i = 0; i < N_VARS; i++) {
        char *base = (char *)&c->d + VARS[i].offset;
        for (k = 0; k < VARS[i].count; k++) {
            if (VARS[i].type == VT_STRING) {
                char **s = (char **)(base + k * sizeof(char *));
                free(*s);
                *s = NULL;
            } else if (VARS[i].type == VT_BINARY) {
                Bin *b = (Bin *)(base + k * sizeof(Bin));
                free(b->data);
                b->data = NULL;
                b->size = 0;
            }
        }
    }
}

static void defaults(Instance *c)
{
    memset(&c->d, 0, sizeof(c->d));
    model_defaults(&c->d);
    c->time = 0.0;
    c->has_next_time = 0;
    c->next_time = 0.0;
    c->terminate = 0;
    c->values_changed = 0;
    c->last_time = 0.0;
}

Instance *core_new(const char *name, const char *token, int is_cosim, int logging_on, EmitFn emit,
                   const void *callbacks, void *env, void (*log_fn)(void))
{
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->emit = emit;
    c->callbacks = callbacks;
    c->env = env;
    c->log_fn = log_fn;
    c->logging_on = logging_on;
    c->is_cosim = is_cosim;
    c->name = (char *)malloc(strlen(name ? name : "") + 1);
    if (c->name) strcpy(c->name, name ? name : "");
    if (token && strcmp(token, MODEL_TOKEN) != 0) {
        core_log(c, ST_ERROR, "logStatusError", "wrong token/GUID %s (expected %s)", token, MODEL_TOKEN);
        free(c->name);
        free(c);
        return NULL;
    }
    defaults(c);
    c->mode = MODE_INSTANTIATED;
    return c;
}

void core_free(Instance *c)
{
    if (!c) return;
    free_dynamic(c);
    free(c->name);
    free(c);
}

int core_reset(Instance *c)
{
    free_dynamic(c);
    defaults(c);
    c->mode = MODE_INSTANTIATED;
    return ST_OK;
}

int core_enter_init(Instance *c, double t0)
{
    if (c->mode != MODE_INSTANTIATED) {
        core_log(c, ST_ERROR, "logStatusError", "initialisation entered twice (reset first)");
        return ST_ERROR;
    }
    c->time = t0;
    c->mode = MODE_INIT;
    return ST_OK;
}

int core_exit_init(Instance *c)
{
    if (c->mode != MODE_INIT) {
        core_log(c, ST_ERROR, "logStatusError", "exit initialisation outside initialisation mode");
        return ST_ERROR;
    }
    model_event(c, 1);
    model_calculate(c);
    c->mode = c->is_cosim ? MODE_STEP : MODE_EVENT;
    return ST_OK;
}

static const VarInfo *find(Instance *c, const char *fn, unsigned vr)
{
    if (vr >= N_VARS) {
        core_log(c, ST_ERROR, "logStatusError", "%s: unknown value reference %u", fn, vr);
        return NULL;
    }
    return &VARS[vr];
}

static int check_type(Instance *c, const char *fn, const VarInfo *v, VarType type, size_t elem)
{
    if (v->type != type || v->size != elem) {
        core_log(c, ST_ERROR, "logStatusError", "%s: variable %s is %s, not %s", fn, v->name,
                 TYPE_NAMES[v->type], TYPE_NAMES[type]);
        return 0;
    }
    return 1;
}

static int check_settable(Instance *c, const char *fn, const VarInfo *v)
{
    if (!v->settable) {
        core_log(c, ST_ERROR, "logStatusError", "%s: variable %s cannot be set", fn, v->name);
        return 0;
    }
    if (c->mode == MODE_TERMINATED) {
        core_log(c, ST_ERROR, "logStatusError", "%s: the instance is terminated", fn);
        return 0;
    }
    if (v->fixed && c->mode != MODE_INSTANTIATED && c->mode != MODE_INIT) {
        core_log(c, ST_ERROR, "logStatusError", "%s: %s is a fixed parameter, settable only before "
                 "initialisation ends", fn, v->name);
        return 0;
    }
    if (v->discrete && c->mode == MODE_CT) {
        core_log(c, ST_ERROR, "logStatusError", "%s: %s is a discrete-time variable, which may not be set "
                 "in continuous-time mode (only in initialisation or event mode)", fn, v->name);
        return 0;
    }
    return 1;
}

static int count_values(const unsigned vr[], size_t nvr, size_t *n)
{
    size_t i;
    *n = 0;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARS) return 0;
        *n += VARS[vr[i]].count;
    }
    return 1;
}

int core_get(Instance *c, const char *fn, VarType type, size_t elem, const unsigned vr[], size_t nvr,
             void *values, size_t nvalues)
{
    size_t i, n, at = 0;
    if (!count_values(vr, nvr, &n) || n != nvalues) {
        core_log(c, ST_ERROR, "logStatusError", "%s: %zu values for these value references, not %zu", fn, n, nvalues);
        return ST_ERROR;
    }
    model_calculate(c);
    for (i = 0; i < nvr; i++) {
        const VarInfo *v = find(c, fn, vr[i]);
        if (!v || !check_type(c, fn, v, type, elem)) return ST_ERROR;
        memcpy((char *)values + at * elem, (const char *)&c->d + v->offset, v->count * elem);
        at += v->count;
    }
    return ST_OK;
}

int core_set(Instance *c, const char *fn, VarType type, size_t elem, const unsigned vr[], size_t nvr,
             const void *values, size_t nvalues)
{
    size_t i, n, at = 0;
    if (!count_values(vr, nvr, &n) || n != nvalues) {
        core_log(c, ST_ERROR, "logStatusError", "%s: %zu values for these value references, not %zu", fn, n, nvalues);
        return ST_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        const VarInfo *v = find(c, fn, vr[i]);
        if (!v || !check_type(c, fn, v, type, elem) || !check_settable(c, fn, v)) return ST_ERROR;
        memcpy((char *)&c->d + v->offset, (const char *)values + at * elem, v->count * elem);
        at += v->count;
    }
    return ST_OK;
}

int core_get_strings(Instance *c, const unsigned vr[], size_t nvr, const char *values[])
{
    size_t i, k, at = 0;
    model_calculate(c);
    for (i = 0; i < nvr; i++) {
        const VarInfo *v = find(c, "getString", vr[i]);
        if (!v || !check_type(c, "getString", v, VT_STRING, sizeof(char *))) return ST_ERROR;
        for (k = 0; k < v->count; k++) {
            const char *s = ((char **)((char *)&c->d + v->offset))[k];
            values[at++] = s ? s : "";
        }
    }
    return ST_OK;
}

int core_set_strings(Instance *c, const unsigned vr[], size_t nvr, const char *const values[])
{
    size_t i, k, at = 0;
    for (i = 0; i < nvr; i++) {
        const VarInfo *v = find(c, "setString", vr[i]);
        if (!v || !check_type(c, "setString", v, VT_STRING, sizeof(char *)) || !check_settable(c, "setString", v))
            return ST_ERROR;
        for (k = 0; k < v->count; k++) {
            char **dst = &((char **)((char *)&c->d + v->offset))[k];
            const char *src = values[at++];
            char *copy = (char *)malloc(strlen(src ? src : "") + 1);
            if (!copy) return ST_ERROR;
            strcpy(copy, src ? src : "");
            free(*dst);
            *dst = copy;
        }
    }
    return ST_OK;
}

int core_get_binary(Instance *c, const unsigned vr[], size_t nvr, size_t sizes[], const uint8_t *values[])
{
    size_t i, k, at = 0;
    model_calculate(c);
    for (i = 0; i < nvr; i++) {
        const VarInfo *v = find(c, "fmi3GetBinary", vr[i]);
        if (!v || !check_type(c, "fmi3GetBinary", v, VT_BINARY, sizeof(Bin))) return ST_ERROR;
        for (k = 0; k < v->count; k++) {
            const Bin *b = &((const Bin *)((const char *)&c->d + v->offset))[k];
            sizes[at] = b->size;
            values[at++] = b->data;
        }
    }
    return ST_OK;
}

int core_set_binary(Instance *c, const unsigned vr[], size_t nvr, const size_t sizes[],
                    const uint8_t *const values[])
{
    size_t i, k, at = 0;
    for (i = 0; i < nvr; i++) {
        const VarInfo *v = find(c, "fmi3SetBinary", vr[i]);
        if (!v || !check_type(c, "fmi3SetBinary", v, VT_BINARY, sizeof(Bin)) || !check_settable(c, "fmi3SetBinary", v))
            return ST_ERROR;
        for (k = 0; k < v->count; k++) {
            Bin *b = &((Bin *)((char *)&c->d + v->offset))[k];
            uint8_t *copy = (uint8_t *)malloc(sizes[at] ? sizes[at] : 1);
            if (!copy) return ST_ERROR;
            if (sizes[at]) memcpy(copy, values[at], sizes[at]);
            free(b->data);
            b->data = copy;
            b->size = sizes[at++];
        }
    }
    return ST_OK;
}

/* -- model exchange ------------------------------------------------------------------------------ */
int core_set_time(Instance *c, double t) { c->time = t; return ST_OK; }

static int check_nx(Instance *c, const char *fn, size_t n, size_t expected)
{
    if (n != expected) {
        core_log(c, ST_ERROR, "logStatusError", "%s: %zu values, the model has %d", fn, n, (int)expected);
        return 0;
    }
    return 1;
}

int core_set_states(Instance *c, const double *x, size_t nx)
{
    if (!check_nx(c, "setContinuousStates", nx, N_STATES)) return ST_ERROR;
    if (N_STATES) model_set_states(c, x);
    return ST_OK;
}

int core_get_states(Instance *c, double *x, size_t nx)
{
    if (!check_nx(c, "getContinuousStates", nx, N_STATES)) return ST_ERROR;
    if (N_STATES) model_get_states(c, x);
    return ST_OK;
}

int core_get_derivatives(Instance *c, double *dx, size_t nx)
{
    if (!check_nx(c, "getDerivatives", nx, N_STATES)) return ST_ERROR;
    if (N_STATES) model_derivatives(c, dx);
    return ST_OK;
}

int core_get_indicators(Instance *c, double *z, size_t nz)
{
    if (!check_nx(c, "getEventIndicators", nz, N_INDICATORS)) return ST_ERROR;
    if (N_INDICATORS) model_indicators(c, z);
    return ST_OK;
}

int core_get_nominals(Instance *c, double *x, size_t nx)
{
    size_t i;
    if (!check_nx(c, "getNominalsOfContinuousStates", nx, N_STATES)) return ST_ERROR;
    for (i = 0; i < nx; i++) x[i] = 1.0;
    return ST_OK;
}

int core_event_update(Instance *c)
{
    c->values_changed = 0;
    model_event(c, 0);
    model_calculate(c);
    return ST_OK;
}

/* -- co-simulation ---------------------------------------------------------------------------- */
static void rhs(Instance *c, double t, const double *x, double *dx)
{
    c->time = t;
    model_set_states(c, x);
    model_derivatives(c, dx);
}

static void rk4(Instance *c, double t, const double *x, double h, double *out)
{
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX];
    int i;
    rhs(c, t, x, k1);
    for (i = 0; i < N_STATES; i++) xs[i] = x[i] + 0.5 * h * k1[i];
    rhs(c, t + 0.5 * h, xs, k2);
    for (i = 0; i < N_STATES; i++) xs[i] = x[i] + 0.5 * h * k2[i];
    rhs(c, t + 0.5 * h, xs, k3);
    for (i = 0; i < N_STATES; i++) xs[i] = x[i] + h * k3[i];
    rhs(c, t + h, xs, k4);
    for (i = 0; i < N_STATES; i++) out[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static int crossed(const double *z0, const double *z1)
{
    int i;
    for (i = 0; i < N_INDICATORS; i++)
        if ((z0[i] > 0.0) != (z1[i] > 0.0)) return 1;
    return 0;
}

/* move the instance to t + h from (t, x); returns 1 (and the state just after it) when an event
 * indicator changed its domain on the way, located by bisection */
static int advance(Instance *c, double t, const double *x, double h, const double *z0)
{
    double xb[NX], z1[NZ];
    double lo = 0.0, hi = h;
    rk4(c, t, x, h, xb);
    c->time = t + h;
    if (N_STATES) model_set_states(c, xb);
    if (!N_INDICATORS) return 0;
    model_indicators(c, z1);
    if (!crossed(z0, z1)) return 0;
    while (hi - lo > 1e-13 * (fabs(t) > 1.0 ? fabs(t) : 1.0)) {
        double mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi) break;
        rk4(c, t, x, mid, xb);
        c->time = t + mid;
        if (N_STATES) model_set_states(c, xb);
        model_indicators(c, z1);
        if (crossed(z0, z1)) hi = mid; else lo = mid;
    }
    rk4(c, t, x, hi, xb);
    c->time = t + hi;
    if (N_STATES) model_set_states(c, xb);
    return 1;
}

int core_do_step(Instance *c, double t, double h, int *terminated)
{
    double t_end = t + h;
    double eps = 1e-10 * (fabs(t_end) > 1.0 ? fabs(t_end) : 1.0);
    double x[NX], z0[NZ];
    int events = 0;
    *terminated = 0;
    if (c->mode != MODE_STEP) {
        core_log(c, ST_ERROR, "logStatusError", "doStep outside step mode");
        return ST_ERROR;
    }
    c->time = t;
    while (1) {
        if (c->has_next_time && c->next_time <= c->time + eps) {      /* a time event now */
            if (++events > 1000) {
                core_log(c, ST_ERROR, "logStatusError", "time events do not advance at t = %g", c->time);
                return ST_ERROR;
            }
            core_event_update(c);
            if (c->terminate) { *terminated = 1; c->last_time = c->time; return ST_OK; }
            continue;
        }
        if (c->time >= t_end - eps) break;
        {
            double seg_end = t_end, t0 = c->time, hh;
            int n, i, event = 0;
            if (c->has_next_time && c->next_time < t_end - eps) seg_end = c->next_time;
            n = (int)ceil((seg_end - t0) / CS_STEP - 1e-9);
            if (n < 1) n = 1;
            hh = (seg_end - t0) / n;
            if (N_INDICATORS) model_indicators(c, z0);
            for (i = 0; i < n && !event; i++) {
                double ta = t0 + i * hh;
                if (N_STATES) model_get_states(c, x);
                event = advance(c, ta, x, hh, z0);
                if (!event && N_INDICATORS) model_indicators(c, z0);
            }
            if (!event) c->time = seg_end;
            else {
                if (++events > 1000) {
                    core_log(c, ST_ERROR, "logStatusError", "state events chatter at t = %g", c->time);
                    return ST_ERROR;
                }
                core_event_update(c);
                if (c->terminate) { *terminated = 1; c->last_time = c->time; return ST_OK; }
            }
        }
    }
    c->time = t_end;
    c->last_time = t_end;
    model_calculate(c);
    return ST_OK;
}
