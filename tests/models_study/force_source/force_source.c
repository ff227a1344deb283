/* A force that follows its command through a first-order lag:  tau dF/dt = gain u - F. */
#include <stdio.h>
#include "model.h"

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    if (!(m->tau > 0.0)) {
        snprintf(msg, msg_len, "force.tau = %g must be > 0 s", m->tau);
        return 1;
    }
    m->F = m->gain * m->u;   /* starts settled on its command */
    m->dF = 0.0;
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    m->dF = (m->gain * m->u - m->F) / m->tau;
    return 0;
}
