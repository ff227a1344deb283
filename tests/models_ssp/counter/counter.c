/* After its k-th doStep: n = k, y = slope * k (exact in binary for the tests' slopes),
 * so that a receiver shows its delay in steps whatever the master's step times are. */
#include "model.h"

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    m->n = 0.0; m->y = 0.0;
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)m; (void)t; (void)msg; (void)msg_len;
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    (void)t; (void)h; (void)msg; (void)msg_len;
    m->n += 1.0;
    m->y = m->slope * m->n;
    return 0;
}
