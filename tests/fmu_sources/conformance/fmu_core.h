/* The shared core of the conformance test FMUs (tests/conformance_fmus.py builds them).
 *
 * A model is a C file that defines the functions declared at the end of this header over the
 * struct ModelData of its generated header model_vars.h (variables, start values, value
 * references, the variable table VARS). This core gives every FMI version's glue the instance,
 * its mode machine, typed variable access by value reference (with the standard's rule that a
 * discrete-time variable is set only in initialisation or event mode, never in continuous-time
 * mode), and the co-simulation step: fixed-step RK4 over the model's ODE with time events
 * stopped at exactly and state events located by bisection, so that one model gives both
 * interfaces. Status codes are the FMI ones (identical in 1.0, 2.0, 3.0 for 0..4). */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 };

typedef enum {
    VT_FLOAT64, VT_FLOAT32, VT_INT8, VT_UINT8, VT_INT16, VT_UINT16, VT_INT32, VT_UINT32,
    VT_INT64, VT_UINT64, VT_BOOL, VT_STRING, VT_BINARY
} VarType;

/* Binary data owned by the instance */
typedef struct { uint8_t *data; size_t size; } Bin;

typedef struct {
    unsigned vr;
    VarType type;
    size_t offset;     /* of the first element in ModelData */
    size_t count;      /* elements (1 for a scalar) */
    size_t size;       /* bytes of one element as stored */
    int settable;      /* an input or a parameter */
    int discrete;      /* discrete-time: not settable in continuous-time mode */
    int fixed;         /* a fixed parameter: settable only before initialisation ends */
    const char *name;
} VarInfo;

typedef enum { MODE_INSTANTIATED, MODE_INIT, MODE_EVENT, MODE_CT, MODE_STEP, MODE_TERMINATED } Mode;

struct Instance;
typedef void (*EmitFn)(struct Instance *c, int status, const char *category, const char *msg);

#include "model_vars.h"

typedef struct Instance {
    ModelData d;
    double time;
    Mode mode;
    int is_cosim;
    int logging_on;
    char *name;
    EmitFn emit;
    const void *callbacks;
    void *env;
    void (*log_fn)(void);
    /* events, filled by the model's model_event() */
    int has_next_time;
    double next_time;
    int terminate;
    int values_changed;
    /* co-simulation: where the last step ended when it ended early (termination) */
    double last_time;
} Instance;

Instance *core_new(const char *name, const char *token, int is_cosim, int logging_on, EmitFn emit,
                   const void *callbacks, void *env, void (*log_fn)(void));
void core_free(Instance *c);
void core_log(Instance *c, int status, const char *category, const char *fmt, ...);
int core_reset(Instance *c);
int core_enter_init(Instance *c, double t0);
int core_exit_init(Instance *c);

/* Typed access: type is the FMI function's type, elem the size of its C element type. */
int core_get(Instance *c, const char *fn, VarType type, size_t elem, const unsigned vr[], size_t nvr,
             void *values, size_t nvalues);
int core_set(Instance *c, const char *fn, VarType type, size_t elem, const unsigned vr[], size_t nvr,
             const void *values, size_t nvalues);
int core_get_strings(Instance *c, const unsigned vr[], size_t nvr, const char *values[]);
int core_set_strings(Instance *c, const unsigned vr[], size_t nvr, const char *const values[]);
int core_get_binary(Instance *c, const unsigned vr[], size_t nvr, size_t sizes[], const uint8_t *values[]);
int core_set_binary(Instance *c, const unsigned vr[], size_t nvr, const size_t sizes[],
                    const uint8_t *const values[]);

/* model exchange */
int core_set_time(Instance *c, double t);
int core_set_states(Instance *c, const double *x, size_t nx);
int core_get_states(Instance *c, double *x, size_t nx);
int core_get_derivatives(Instance *c, double *dx, size_t nx);
int core_get_indicators(Instance *c, double *z, size_t nz);
int core_get_nominals(Instance *c, double *x, size_t nx);
/* one pass of the event iteration: the model updates its discrete states */
int core_event_update(Instance *c);

/* co-simulation: 1 when the model asked to terminate during the step (c->last_time says when) */
int core_do_step(Instance *c, double t, double h, int *terminated);

/* -- what each model defines ----------------------------------------------------------------- */
void model_calculate(Instance *c);                       /* outputs from time, states, inputs */
void model_get_states(const Instance *c, double *x);
void model_set_states(Instance *c, const double *x);
void model_derivatives(const Instance *c, double *dx);
void model_indicators(const Instance *c, double *z);
/* at initialisation (init = 1) or at an event: update discrete states; set has_next_time,
 * next_time, terminate, values_changed */
void model_event(Instance *c, int init);

#endif
