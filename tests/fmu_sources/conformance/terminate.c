/* Output t_out = time; a time event at t_stop where the model asks to end the simulation. */
#include <math.h>
#include "fmu_core.h"

void model_calculate(Instance *c) { c->d.t_out = c->time; }
void model_get_states(const Instance *c, double *x) { (void)c; (void)x; }
void model_set_states(Instance *c, const double *x) { (void)c; (void)x; }
void model_derivatives(const Instance *c, double *dx) { (void)c; (void)dx; }
void model_indicators(const Instance *c, double *z) { (void)c; (void)z; }

void model_event(Instance *c, int init)
{
    double eps = 1e-10 * (fabs(c->time) > 1.0 ? fabs(c->time) : 1.0);
    (void)init;
    c->has_next_time = 1;
    c->next_time = c->d.t_stop;
    if (c->time >= c->d.t_stop - eps) {
        c->terminate = 1;
        c->has_next_time = 0;
        core_log(c, ST_OK, "logEvents", "t_stop = %g reached: asking to terminate", c->d.t_stop);
    }
}
