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

/* Classical RK4 with the force held constant over the step. */
int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    int n = (int)m->substeps;
    double dt = h / n;
    (void)t; (void)msg; (void)msg_len;
    for (int i = 0; i < n; i++) {
        double x = m->x, v = m->v;
        double k1x = v, k1v = acceleration(m, x, v);
        double k2x = v + 0.5 * dt * k1v, k2v = acceleration(m, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v);
        double k3x = v + 0.5 * dt * k2v, k3v = acceleration(m, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v);
        double k4x = v + dt * k3v, k4v = acceleration(m, x + dt * k3x, v + dt * k3v);
        m->x = x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        m->v = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    m->dx = m->v;
    m->dv = acceleration(m, m->x, m->v);
    compute_outputs(m);
    return 0;
}
