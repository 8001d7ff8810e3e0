/* The master's per-step loop for slaves that are in-process co-simulation FMUs with Float64 ports.
 *
 * Why by hand: no library offers an FMU stepping loop callable from Python that works on the
 * master's own bus (a ctypes double array that the FMUs read and write in place, the record rows
 * copied from it); libcosim and FMPy own their buses and their loops. This file does exactly
 * what cosim/core/master.py's _Run._steps does for rows k0 .. k1-1, in the same order and with
 * the same floating-point operations, so that the records are bit-identical: see
 * cosim/core/steploop.py for the data it is given and for what Python does when it stops early.
 *
 * Built at first use into a plain shared library (no Python headers) and called through cffi's
 * ABI mode, like the FMUs themselves. Compile with -ffp-contract=off: a fused multiply-add in
 * a * u + b or t0 + k * h would round differently from Python's two operations.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#pragma STDC FP_CONTRACT OFF

/* FMI 1.0 and 2.0: fmi(2)SetReal / fmi(2)GetReal / fmi(2)DoStep; FMI 3.0: fmi3SetFloat64 ... */
typedef int (*set12_t)(void *, const unsigned int *, size_t, const double *);
typedef int (*get12_t)(void *, const unsigned int *, size_t, double *);
typedef int (*do1_t)(void *, double, double, unsigned char);
typedef int (*do2_t)(void *, double, double, int);
typedef int (*set3_t)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*get3_t)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*do3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);

enum { KIND_FMU = 0, KIND_TABLE = 1 };

/* One slave of the stepping order (keep in step with the cdef in steploop.py). */
typedef struct {
    int64_t kind;             /* KIND_FMU, or KIND_TABLE: cosim.core.sources.TableSource */
    int64_t multiple;         /* steps when k % multiple == 0 */
    double dt;                /* multiple * h, computed in Python */
    const int64_t *copies;    /* n_copies (dst, src) bus index pairs copied before the step */
    int64_t n_copies;
    /* the input stage: latches, then u[i] = a * u[i] + b */
    const int64_t *latch_i;
    const int64_t *latch_p;
    double *held;
    int64_t n_latch;
    int64_t *count;           /* the stage's step counter (its latch clock), NULL without latches */
    int64_t stage_multiple;
    const int64_t *aff_i;
    const double *aff_a;
    const double *aff_b;
    int64_t n_aff;
    /* the FMU */
    int64_t fmi;              /* 1, 2 or 3 */
    void *set;
    void *dostep;
    void *get;
    void *c;
    const void *in_vr;
    int64_t n_in_vr;
    int64_t n_in;
    double *u;
    const void *out_vr;
    int64_t n_out_vr;
    int64_t n_out;
    double *y;
    const void *pre_vr;       /* outputs read before doStep (after the inputs are set), n_pre = 0: none */
    int64_t n_pre_vr;
    int64_t n_pre;
    double *pre_y;
    bool *flags;              /* FMI 3.0: eventHandlingNeeded, terminateSimulation, earlyReturn */
    double *last;             /* FMI 3.0: lastSuccessfulTime */
    /* a table source: n_rows x n_out samples, row-major, sample i at t_start + i sample_time */
    const double *table;
    int64_t n_rows;
    double t_start;
    double sample_time;
} cosim_slave;

/* Where the loop stopped: step k, slave index, which call (0 set, 1 doStep, 2 get (before or
 * after doStep), 3 FMI 3.0 terminateSimulation), the status it returned. */
typedef struct {
    int64_t k;
    int64_t slave;
    int64_t call;
    int64_t status;
} cosim_stop;

/* The FMU's three calls of one step (set inputs, doStep, get outputs) from t to t + s->dt.
 * 0 when every call succeeded; else 1 with the failed call (0 set, 1 doStep, 2 get, 3 FMI 3.0
 * terminateSimulation) and its status. Shared by the master's loop and the lockstep batch. */
static int step_fmu(const cosim_slave *s, double *u, double t, int64_t *call, int64_t *status_out)
{
    /* *call is the FMI call in progress (0 set inputs, 1 doStep, 2 get outputs, 3 terminated),
     * written before each call so that the exit guard can say which one an FMU left the process in */
    int st = 0;
    *call = 0;
    if (s->fmi == 3) {
        if (s->n_in) {
            st = ((set3_t)s->set)(s->c, (const uint32_t *)s->in_vr, (size_t)s->n_in_vr, u, (size_t)s->n_in);
            if (st > 1)
                goto failed;
        }
        if (s->n_pre) {
            /* outputs with feedthrough that the FMU computes on get: their value at t, before the step */
            *call = 2;
            st = ((get3_t)s->get)(s->c, (const uint32_t *)s->pre_vr, (size_t)s->n_pre_vr, s->pre_y, (size_t)s->n_pre);
            if (st > 1)
                goto failed;
        }
        *call = 1;
        st = ((do3_t)s->dostep)(s->c, t, s->dt, true, s->flags, s->flags + 1, s->flags + 2, s->last);
        if (st > 1)
            goto failed;
        *call = 2;
        if (s->n_out) {
            st = ((get3_t)s->get)(s->c, (const uint32_t *)s->out_vr, (size_t)s->n_out_vr, s->y, (size_t)s->n_out);
            if (st > 1)
                goto failed;
        }
        if (s->flags[1]) {
            *call = 3;
            st = 0;
            goto failed;
        }
    } else {
        if (s->n_in) {
            st = ((set12_t)s->set)(s->c, (const unsigned int *)s->in_vr, (size_t)s->n_in_vr, u);
            if (st > 1)
                goto failed;
        }
        if (s->n_pre) {
            *call = 2;
            st = ((get12_t)s->get)(s->c, (const unsigned int *)s->pre_vr, (size_t)s->n_pre_vr, s->pre_y);
            if (st > 1)
                goto failed;
        }
        *call = 1;
        st = s->fmi == 2 ? ((do2_t)s->dostep)(s->c, t, s->dt, 1)
                         : ((do1_t)s->dostep)(s->c, t, s->dt, 1);
        if (st > 1)
            goto failed;
        *call = 2;
        if (s->n_out) {
            st = ((get12_t)s->get)(s->c, (const unsigned int *)s->out_vr, (size_t)s->n_out_vr, s->y);
            if (st > 1)
                goto failed;
        }
    }
    return 0;
failed:
    *status_out = st;
    return 1;
}

int64_t cosim_steploop(double *bus, int64_t width, double *rows, int64_t base, int64_t k0, int64_t k1,
                       double t0, double h, const int64_t *pre, int64_t n_pre,
                       const cosim_slave *slaves, int64_t n_slaves, cosim_stop *stop)
{
    for (int64_t k = k0; k < k1; k++) {
        const double t = t0 + (double)k * h;           /* from the step counter, never accumulated */
        memcpy(rows + (k - base) * width, bus, (size_t)width * sizeof(double));
        for (int64_t i = 0; i < n_pre; i++)
            bus[pre[2 * i]] = bus[pre[2 * i + 1]];
        for (int64_t j = 0; j < n_slaves; j++) {
            const cosim_slave *s = &slaves[j];
            if (!(s->multiple == 1 || k % s->multiple == 0))
                continue;
            /* where the loop is, for the exit guard below (two stores: the FMU calls cost
             * microseconds) */
            stop->k = k;
            stop->slave = j;
            for (int64_t i = 0; i < s->n_copies; i++)
                bus[s->copies[2 * i]] = bus[s->copies[2 * i + 1]];
            if (s->kind == KIND_TABLE) {
                /* TableSource.step: the sample at t + dt, int(round(...)) (rint: half to even,
                 * as Python's round), the last one held */
                int64_t row = (int64_t)rint((t + s->dt - s->t_start) / s->sample_time);
                if (row >= s->n_rows)
                    row = s->n_rows - 1;
                if (row < 0)                      /* Python's negative index (not reached) */
                    row += s->n_rows;
                if (s->n_out)
                    memcpy(s->y, s->table + row * s->n_out, (size_t)s->n_out * sizeof(double));
                continue;
            }
            double *u = s->u;
            if (s->count != NULL) {
                const int64_t kl = s->count[0] * s->stage_multiple;
                s->count[0] += 1;
                for (int64_t i = 0; i < s->n_latch; i++) {
                    if (kl % s->latch_p[i] == 0)
                        s->held[i] = u[s->latch_i[i]];
                    else
                        u[s->latch_i[i]] = s->held[i];
                }
            }
            for (int64_t i = 0; i < s->n_aff; i++) {
                const double p = s->aff_a[i] * u[s->aff_i[i]];
                u[s->aff_i[i]] = p + s->aff_b[i];
            }
            int64_t st = 0;
            /* step_fmu keeps stop->call at the FMI call in progress, for the exit guard below */
            if (step_fmu(s, u, t, &stop->call, &st))
                goto failed;
            continue;
        failed:
            stop->k = k;
            stop->slave = j;
            stop->status = st;
            return 1;
        }
    }
    return 0;
}

/* The exit guard (cosim/fmi/exit_guard.py): an FMU that calls exit() inside one of its functions
 * ends the process with no word from Python, whose own exit handlers do not run. While a command
 * runs, the handler registered here hands the exit status to a Python callback (the interpreter is
 * alive then, the FMU call in progress on the stack), which says which FMU and which call; outside
 * a command (report NULL) it does nothing, so that a normal interpreter exit never calls into
 * Python after Python has finalised. */
typedef void (*cosim_exit_report_t)(int);
static volatile cosim_exit_report_t exit_report = NULL;

#if defined(__GLIBC__)
static void cosim_on_exit(int status, void *arg)
{
    (void)arg;
    cosim_exit_report_t f = exit_report;
    exit_report = NULL;
    if (f != NULL)
        f(status);
}
#else
static void cosim_atexit(void)
{
    cosim_exit_report_t f = exit_report;
    exit_report = NULL;
    if (f != NULL)
        f(-1);                            /* the status is not known without on_exit */
}
#endif

int64_t cosim_exit_guard(cosim_exit_report_t report)
{
    static int registered = 0;
    exit_report = report;
    if (!registered) {
#if defined(__GLIBC__)
        if (on_exit(cosim_on_exit, NULL) != 0)
            return -1;
#else
        if (atexit(cosim_atexit) != 0)
            return -1;
#endif
        registered = 1;
    }
    return 0;

}

/* One master step of a lockstep batch: every member j with alive[j] != 0 makes its FMU's three
 * calls from t to t + dt (cosim/loop/lockstep.py). The members are instances of one FMU; the
 * batch keeps their inputs and outputs column by column (value i of member j at cols[i * ld + j],
 * so that numpy works on contiguous columns) and each member's FMU reads and writes its own small
 * buffers: the inputs are copied into them before the step and the outputs out after it. A member
 * whose call fails is left out from then on (alive[j] = 0) with the call and status in call[j],
 * status[j]; the others go on. Returns the number of members that failed in this step. */
int64_t cosim_lockstep(const cosim_slave *members, int64_t n, uint8_t *alive, double t,
                       int64_t *call, int64_t *status, const double *ucols, double *ycols, int64_t ld)
{
    int64_t failed = 0;
    for (int64_t j = 0; j < n; j++) {
        if (!alive[j])
            continue;
        const cosim_slave *s = &members[j];
        double *u = s->u;
        for (int64_t i = 0; i < s->n_in; i++)
            u[i] = ucols[i * ld + j];
        if (step_fmu(s, u, t, &call[j], &status[j])) {
            alive[j] = 0;
            failed++;
            continue;
        }
        const double *y = s->y;
        for (int64_t i = 0; i < s->n_out; i++)
            ycols[i * ld + j] = y[i];
    }
    return failed;
}
