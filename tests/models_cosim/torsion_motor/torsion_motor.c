/* Torsion motor (see torsion_motor.toml for the equations). */
#include <stdio.h>
#include "model.h"

static double torque(const ModelData *m, double angle, double speed) {
    return m->bias + m->gain * m->u - m->stiffness * (angle - m->angle0) - m->damping * speed;
}

/* the inputs tau after the step start: the speed moves with its derivative a (0 unless
 * sent), the angle with the integral of that speed, theta_k + (v + a tau/2) tau */
static double angle_at(const ModelData *m, double tau) { return m->angle + (m->speed + 0.5 * m->dspeed * tau) * tau; }
static double speed_at(const ModelData *m, double tau) { return m->speed + m->dspeed * tau; }

static double work_rate(const ModelData *m, double tau) {
    double w = speed_at(m, tau);
    return torque(m, angle_at(m, tau), w) * w;
}

static void outputs_at(ModelData *m, double tau) {
    m->T = torque(m, angle_at(m, tau), speed_at(m, tau));
    m->dwork = m->T * speed_at(m, tau);
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    m->work = 0.0;
    m->dspeed = 0.0;
    outputs_at(m, 0.0);
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    outputs_at(m, 0.0);
    return 0;
}

/* RK4 sub-steps of W (its rate depends on time only, through the moving inputs);
 * outputs at the step end. */
int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    int n = (int)m->substeps;
    double dt = h / n;
    (void)t;
    for (int i = 0; i < n; i++) {
        double tau = i * dt;
        m->work += dt / 6.0 * (work_rate(m, tau) + 4.0 * work_rate(m, tau + 0.5 * dt) + work_rate(m, tau + dt));
    }
    if (!(m->work == m->work)) {
        snprintf(msg, msg_len, "motor.work became non-finite in the step from t = %g s", t);
        return 1;
    }
    outputs_at(m, h);
    return 0;
}
