/* Isothermal air spring (see air_spring.toml for the equations). */
#include <stdio.h>
#include "model.h"

static double pressure_rate(const ModelData *m, double p, double x) {
    double volume = m->area * (x + m->dead_length);
    return (m->p_amb * m->q_per_volt * m->u - p * m->area * m->v) / volume;
}

static void compute_outputs(ModelData *m) {
    m->F = (m->p - m->p_amb) * m->area - m->damping * m->v;
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    if (!(m->x + m->dead_length > 0.0)) {
        snprintf(msg, msg_len, "ram.position = %g m leaves no air column (needs > -%g m)", m->x, m->dead_length);
        return 1;
    }
    m->p = m->p0;
    m->dp = pressure_rate(m, m->p, m->x);
    compute_outputs(m);
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    m->dp = pressure_rate(m, m->p, m->x);
    compute_outputs(m);
    return 0;
}

/* RK4 sub-steps; the rod moves linearly with the held rate inside the step. */
int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    int n = (int)m->substeps;
    double dt = h / n, x0 = m->x, p = m->p;
    (void)t;
    for (int i = 0; i < n; i++) {
        double x = x0 + m->v * i * dt;
        double k1 = pressure_rate(m, p, x);
        double k2 = pressure_rate(m, p + 0.5 * dt * k1, x + 0.5 * dt * m->v);
        double k3 = pressure_rate(m, p + 0.5 * dt * k2, x + 0.5 * dt * m->v);
        double k4 = pressure_rate(m, p + dt * k3, x + dt * m->v);
        p += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        if (!(p > 0.0)) {
            snprintf(msg, msg_len, "chamber.p fell to %g Pa (vented below vacuum)", p);
            return 1;
        }
    }
    m->p = p;
    m->x = x0 + m->v * h;
    m->dp = pressure_rate(m, m->p, m->x);
    compute_outputs(m);
    return 0;
}
