/* Discrete PI controller (its own doStep, no continuous states): over a step
 * [t, t+h] the measured angle is held; the integral part grows by Ki*e*h and
 * u = clamp(Kp*e + I) is the output at t+h. Anti-windup (conditional
 * integration): while u is saturated, the integral does not grow further in
 * the saturated direction, so the boom does not overshoot by the wound-up
 * integral once it leaves saturation. */
#include <stdio.h>
#include "model.h"

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

static void compute_output(ModelData *m) {
    m->error = m->setpoint - m->angle;
    m->u = clamp(m->kp * m->error + m->integral, m->u_min, m->u_max);
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    if (!(m->u_min < m->u_max)) {
        snprintf(msg, msg_len, "pi.uMin = %g must be < pi.uMax = %g", m->u_min, m->u_max);
        return 1;
    }
    m->integral = 0.0;
    compute_output(m);
    return 0;
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    compute_output(m);   /* no states: the outputs only */
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    (void)t; (void)msg; (void)msg_len;
    double e = m->setpoint - m->angle;
    double unclamped = m->kp * e + m->integral;
    int winding = (unclamped >= m->u_max && e > 0.0) || (unclamped <= m->u_min && e < 0.0);
    if (!(m->anti_windup != 0.0 && winding))
        m->integral += m->ki * e * h;
    compute_output(m);
    return 0;
}
