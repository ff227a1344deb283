/* Mass-spring-damper:  m·dv/dt = F − k·x − d·v,  dx/dt = v. */
#include <stdio.h>
#include "model.h"

static double damping(const ModelData *m) { return m->damper_enabled != 0.0 ? m->d : 0.0; }

static double acceleration(const ModelData *m, double x, double v) {
    return (m->F - m->k * x - damping(m) * v) / m->m;
}

static void compute_outputs(ModelData *m) {
    m->support_F = m->k * m->x + damping(m) * m->v;
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    if (!(m->m > 0.0)) {
        snprintf(msg, msg_len, "mass.m = %g must be > 0 kg", m->m);
        return 1;
    }
    m->x = m->x0;
    m->v = m->v0;
    m->dx = m->v;
    m->dv = acceleration(m, m->x, m->v);
    compute_outputs(m);
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    m->dx = m->v;
    m->dv = acceleration(m, m->x, m->v);
    compute_outputs(m);
    return 0;
}

/* No model_do_step: the table asks for fmu_build's default RK4 step over
 * model_derivatives (do_step = "default", substeps = "solver.substeps"). */
