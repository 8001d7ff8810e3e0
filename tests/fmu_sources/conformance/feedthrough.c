/* Every input copied to its output, each of its own type (the types of the FMI version). */
#include <stdlib.h>
#include <string.h>
#include "fmu_core.h"

void model_calculate(Instance *c)
{
    ModelData *d = &c->d;
    d->real_c_out = d->real_c_in;
    d->real_d_out = d->real_d_in;
    d->int32_out = d->int32_in;
    d->boolean_out = d->boolean_in;
    d->option_out = d->option_in;
    if (!d->string_out || strcmp(d->string_out, d->string_in ? d->string_in : "") != 0) {
        free(d->string_out);
        d->string_out = dup_str(d->string_in ? d->string_in : "");
    }
#if FMI_MAJOR == 3
    d->float32_out = d->float32_in;
    d->int8_out = d->int8_in;
    d->uint8_out = d->uint8_in;
    d->int16_out = d->int16_in;
    d->uint16_out = d->uint16_in;
    d->uint32_out = d->uint32_in;
    d->int64_out = d->int64_in;
    d->uint64_out = d->uint64_in;
    if (d->binary_out.size != d->binary_in.size || !d->binary_out.data ||
        memcmp(d->binary_out.data, d->binary_in.data, d->binary_in.size) != 0) {
        free(d->binary_out.data);
        d->binary_out.data = (uint8_t *)malloc(d->binary_in.size ? d->binary_in.size : 1);
        if (d->binary_in.size) memcpy(d->binary_out.data, d->binary_in.data, d->binary_in.size);
        d->binary_out.size = d->binary_in.size;
    }
#endif
}

void model_get_states(const Instance *c, double *x) { (void)c; (void)x; }
void model_set_states(Instance *c, const double *x) { (void)c; (void)x; }
void model_derivatives(const Instance *c, double *dx) { (void)c; (void)dx; }
void model_indicators(const Instance *c, double *z) { (void)c; (void)z; }
void model_event(Instance *c, int init) { (void)init; c->has_next_time = 0; }
