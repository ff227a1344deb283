#include "relief_valve.h"
#include "two_port.h"

void relief_valve_evaluate(ComponentIO *io) {
    const ReliefValveParams *r = (const ReliefValveParams *)io->par;
    /* C1 ramp: quadratic over [-w/2, w/2] around the cracking pressure */
    const double w = r->cornerWidth, G = r->conductance;
    const double e = (io->p[RELIEF_VALVE_PORT_A] - io->p[RELIEF_VALVE_PORT_B]) - r->crackingPressure;
    double Q, dQ;
    if (e <= -0.5 * w) {
        Q = 0.0;
        dQ = 0.0;
    } else if (e >= 0.5 * w) {
        Q = G * e;
        dQ = G;
    } else {
        const double s = e + 0.5 * w;
        Q = G * s * s / (2.0 * w);
        dQ = G * s / w;
    }
    two_port_flow(io, RELIEF_VALVE_PORT_A, RELIEF_VALVE_PORT_B, Q, dQ);
    io->y[RELIEF_VALVE_OUT_Q] = Q;
}

/* Q from A to B: dQ/dp_A = -d q[A]/dp_A. */
void relief_valve_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    J->dy_dp[RELIEF_VALVE_OUT_Q][RELIEF_VALVE_PORT_A] = -io->dq_dp[RELIEF_VALVE_PORT_A][RELIEF_VALVE_PORT_A];
    J->dy_dp[RELIEF_VALVE_OUT_Q][RELIEF_VALVE_PORT_B] = -io->dq_dp[RELIEF_VALVE_PORT_A][RELIEF_VALVE_PORT_B];
}

void relief_valve_bounds(const ComponentIO *io, ComponentBounds *b) {
    const ReliefValveParams *r = (const ReliefValveParams *)io->par;
    b->port_slope[RELIEF_VALVE_PORT_A] = r->conductance;
    b->port_slope[RELIEF_VALVE_PORT_B] = r->conductance;
}

/* The ramp is quadratic only in its corner: Q'' = G / w there, 0 elsewhere. */
void relief_valve_flow_curvature(const ComponentIO *io, const ComponentDirection *a, const ComponentDirection *b,
                                 double *q2) {
    enum { A = RELIEF_VALVE_PORT_A, B = RELIEF_VALVE_PORT_B };
    const ReliefValveParams *r = (const ReliefValveParams *)io->par;
    const double w = r->cornerWidth, e = (io->p[A] - io->p[B]) - r->crackingPressure;
    const double c = (e > -0.5 * w && e < 0.5 * w) ? r->conductance / w : 0.0;
    two_port_curvature(q2, A, B, c * (a->p[A] - a->p[B]) * (b->p[A] - b->p[B]));
}

/* The quadratic ramp: z = 0 and 1 at cracking -/+ cornerWidth/2. */
void relief_valve_switches(const ComponentIO *io, double *z) {
    const ReliefValveParams *r = (const ReliefValveParams *)io->par;
    const double e = (io->p[RELIEF_VALVE_PORT_A] - io->p[RELIEF_VALVE_PORT_B]) - r->crackingPressure;
    z[0] = e / r->cornerWidth + 0.5;
}
