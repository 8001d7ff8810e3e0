/* A counter raised by one at every whole second (time events); level = counter / 2. No state. */
#include <math.h>
#include "fmu_core.h"

void model_calculate(Instance *c) { c->d.level = 0.5 * c->d.counter; }
void model_get_states(const Instance *c, double *x) { (void)c; (void)x; }
void model_set_states(Instance *c, const double *x) { (void)c; (void)x; }
void model_derivatives(const Instance *c, double *dx) { (void)c; (void)dx; }
void model_indicators(const Instance *c, double *z) { (void)c; (void)z; }

void model_event(Instance *c, int init)
{
    double eps = 1e-10 * (fabs(c->time) > 1.0 ? fabs(c->time) : 1.0);
    if (init) {
        c->next_time = floor(c->time + eps) + 1.0;
    } else if (c->has_next_time && c->time >= c->next_time - eps) {
        c->d.counter += 1;
        c->next_time += 1.0;
    }
    c->has_next_time = 1;
}
