/* The outputs after a doStep are the inputs that step was given. */
#include "model.h"

static void copy(ModelData *m) { m->x_seen = m->x; m->n_seen = m->n; m->b_seen = m->b; m->p_seen = m->p; }

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    copy(m);
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)m; (void)t; (void)msg; (void)msg_len;
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    (void)t; (void)h; (void)msg; (void)msg_len;
    copy(m);
    return 0;
}
