#include <math.h>
#include "motor.h"
#include "two_port.h"

#define TWO_PI 6.283185307179586

void motor_evaluate(ComponentIO *io) {
    const MotorParams *m = (const MotorParams *)io->par;
    const double w = io->u[MOTOR_IN_SPEED];
    const double dp = io->p[MOTOR_PORT_A] - io->p[MOTOR_PORT_B];
    const double Q = m->displacement * w / TWO_PI + m->leakage * dp;
    two_port_flow(io, MOTOR_PORT_A, MOTOR_PORT_B, Q, m->leakage);
    io->y[MOTOR_OUT_Q] = Q;
    io->y[MOTOR_OUT_T] = m->mechanicalEfficiency * m->displacement * dp / TWO_PI
                       - m->coulombTorque * tanh(w / m->frictionTanhSpeed) - m->viscousTorque * w;
}

void motor_bounds(const ComponentIO *io, ComponentBounds *b) {
    const MotorParams *m = (const MotorParams *)io->par;
    b->port_slope[MOTOR_PORT_A] = m->leakage;
    b->port_slope[MOTOR_PORT_B] = m->leakage;
}
