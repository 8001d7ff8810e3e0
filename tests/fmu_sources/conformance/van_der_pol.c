/* The Van der Pol oscillator: x0' = x1, x1' = mu (1 - x0^2) x1 - x0 (smooth; for accuracy). */
#include "fmu_core.h"

void model_calculate(Instance *c)
{
    ModelData *d = &c->d;
    d->der_x0 = d->x1;
    d->der_x1 = d->mu * (1.0 - d->x0 * d->x0) * d->x1 - d->x0;
}

void model_get_states(const Instance *c, double *x) { x[0] = c->d.x0; x[1] = c->d.x1; }
void model_set_states(Instance *c, const double *x) { c->d.x0 = x[0]; c->d.x1 = x[1]; }

void model_derivatives(const Instance *c, double *dx)
{
    dx[0] = c->d.x1;
    dx[1] = c->d.mu * (1.0 - c->d.x0 * c->d.x0) * c->d.x1 - c->d.x0;
}

void model_indicators(const Instance *c, double *z) { (void)c; (void)z; }
void model_event(Instance *c, int init) { (void)init; c->has_next_time = 0; }
