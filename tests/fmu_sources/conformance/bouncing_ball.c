/* A ball falling from h = 1 m under gravity g and bouncing with restitution e: one state event
 * per bounce (indicator h). Once a rebound speed is below v_min the ball stays on the ground
 * (on_ground, no more events). Discrete outputs: bounces (Int32), on_ground (Boolean). */
#include <float.h>
#include "fmu_core.h"

void model_calculate(Instance *c)
{
    ModelData *d = &c->d;
    d->der_h = d->on_ground ? 0.0 : d->v;
    d->der_v = d->on_ground ? 0.0 : -d->g;
#if FMI_MAJOR == 3
    d->z_h = d->on_ground ? 1.0 : d->h;
#endif
}

void model_get_states(const Instance *c, double *x) { x[0] = c->d.h; x[1] = c->d.v; }
void model_set_states(Instance *c, const double *x) { c->d.h = x[0]; c->d.v = x[1]; }

void model_derivatives(const Instance *c, double *dx)
{
    dx[0] = c->d.on_ground ? 0.0 : c->d.v;
    dx[1] = c->d.on_ground ? 0.0 : -c->d.g;
}

void model_indicators(const Instance *c, double *z) { z[0] = c->d.on_ground ? 1.0 : c->d.h; }

void model_event(Instance *c, int init)
{
    ModelData *d = &c->d;
    (void)init;
    c->has_next_time = 0;
    if (!d->on_ground && d->h <= 0.0 && d->v < 0.0) {
        d->h = DBL_MIN;              /* just above the ground: the indicator is back in z > 0 */
        d->v = -d->e * d->v;
        d->bounces += 1;
        if (d->v < d->v_min) {
            d->v = 0.0;
            d->h = 0.0;
            d->on_ground = 1;
        }
        c->values_changed = 1;
    }
}
