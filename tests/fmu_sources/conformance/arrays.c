/* FMI 3.0 arrays and Float32: x_dot = u - k x (x, u of size n, a structural parameter),
 * y = x as Float32, m = k [[1, 2], [3, 4]] (a 2x2 Float64 output). */
#include "fmu_core.h"

#define N 3

void model_calculate(Instance *c)
{
    ModelData *d = &c->d;
    int i;
    for (i = 0; i < N; i++) {
        d->y[i] = (float)d->x[i];
        d->der_x[i] = d->u[i] - (double)d->k * d->x[i];
    }
    for (i = 0; i < 4; i++) d->m[i] = (double)d->k * (i + 1);
}

void model_get_states(const Instance *c, double *x) { int i; for (i = 0; i < N; i++) x[i] = c->d.x[i]; }
void model_set_states(Instance *c, const double *x) { int i; for (i = 0; i < N; i++) c->d.x[i] = x[i]; }

void model_derivatives(const Instance *c, double *dx)
{
    int i;
    for (i = 0; i < N; i++) dx[i] = c->d.u[i] - (double)c->d.k * c->d.x[i];
}

void model_indicators(const Instance *c, double *z) { (void)c; (void)z; }
void model_event(Instance *c, int init) { (void)init; c->has_next_time = 0; }
