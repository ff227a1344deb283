/* A linear spring-damper with a stair counter that can end the run or refuse a
 * step (see stair_spring.toml): the two fmi2Discard answers of model.h. */
#include <math.h>
#include <stdio.h>
#include "model.h"

static void compute_outputs(ModelData *m, double t) {
    m->F = m->preload - m->k * (m->x - m->x_ref) - m->c * m->v;
    /* treads passed by t; the margin keeps a grid time t = n * period on tread n */
    m->count = floor(t / m->period + 1e-9);
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)msg; (void)msg_len;
    compute_outputs(m, t);
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)msg; (void)msg_len;
    compute_outputs(m, t);
    return 0;
}

/* The rod moves linearly with the held rate over the step. Both refusals come
 * before anything changes: the model takes no part of such a step (model.h). */
int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    if (t >= m->end_time - 1e-6 * h) {
        snprintf(msg, msg_len, "run.endTime = %g s reached", m->end_time);
        return MODEL_STEP_ENDED;
    }
    if (t >= m->max_from - 1e-6 * h && h > m->max_step * (1.0 + 1e-9)) {
        snprintf(msg, msg_len, "h = %g s is longer than step.max = %g s", h, m->max_step);
        return MODEL_STEP_REFUSED;
    }
    m->x += m->v * h;
    compute_outputs(m, t + h);
    return 0;
}
