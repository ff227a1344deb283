/* After its k-th doStep: count = k, flag = k odd, value = the step's end time:
 * each output names the step that made it, so a receiver shows any delay. */
#include "model.h"

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)msg; (void)msg_len;
    m->value = t; m->count = 0.0; m->flag = 0.0;
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)m; (void)t; (void)msg; (void)msg_len;
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    (void)msg; (void)msg_len;
    m->count += 1.0;
    m->flag = ((long)m->count % 2 == 1) ? 1.0 : 0.0;
    m->value = t + h;
    return 0;
}
