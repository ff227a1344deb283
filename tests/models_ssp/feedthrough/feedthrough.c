/* y after a doStep is the input u that step was given: one step of delay per link. */
#include "model.h"

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    m->y = m->u;
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)m; (void)t; (void)msg; (void)msg_len;
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    (void)t; (void)h; (void)msg; (void)msg_len;
    m->y = m->u;
    return 0;
}
