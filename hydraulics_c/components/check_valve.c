#include <math.h>
#include "../orifice.h"
#include "../smooth.h"
#include "leakage.h"
#include "check_valve.h"
#include "two_port.h"

void check_valve_evaluate(ComponentIO *io) {
    const CheckValveParams *c = (const CheckValveParams *)io->par;
    const double leak = leakage_at_temperature(c->leakage, io->g);
    const double dp = io->p[CHECK_VALVE_PORT_A] - io->p[CHECK_VALVE_PORT_B];
    double ds, df;
    const double s = smooth_step((dp - c->crackingPressure) / c->openingPressure, &ds);
    const double f = orifice_flow(1.0, dp, io->g->laminar_pressure_drop, &df); /* law per unit opening */
    const double Q = c->coefficient * s * f + leak * dp;
    const double dQ = c->coefficient * (s * df + ds / c->openingPressure * f) + leak;
    two_port_flow(io, CHECK_VALVE_PORT_A, CHECK_VALVE_PORT_B, Q, dQ);
    io->y[CHECK_VALVE_OUT_Q] = Q;
    io->y[CHECK_VALVE_OUT_OPENING] = s;
}

/* Q from A to B (its slope is the port flows'), opening s(dp) with ds/ddp = S'/openingPressure. */
void check_valve_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    const CheckValveParams *c = (const CheckValveParams *)io->par;
    const double dp = io->p[CHECK_VALVE_PORT_A] - io->p[CHECK_VALVE_PORT_B];
    double ds;
    smooth_step((dp - c->crackingPressure) / c->openingPressure, &ds);
    J->dy_dp[CHECK_VALVE_OUT_Q][CHECK_VALVE_PORT_A] = -io->dq_dp[CHECK_VALVE_PORT_A][CHECK_VALVE_PORT_A];
    J->dy_dp[CHECK_VALVE_OUT_Q][CHECK_VALVE_PORT_B] = -io->dq_dp[CHECK_VALVE_PORT_A][CHECK_VALVE_PORT_B];
    J->dy_dp[CHECK_VALVE_OUT_OPENING][CHECK_VALVE_PORT_A] = ds / c->openingPressure;
    J->dy_dp[CHECK_VALVE_OUT_OPENING][CHECK_VALVE_PORT_B] = -ds / c->openingPressure;
}

void check_valve_bounds(const ComponentIO *io, ComponentBounds *b) {
    const CheckValveParams *c = (const CheckValveParams *)io->par;
    const double leak = leakage_at_temperature(c->leakage, io->g);
    /* the orifice's steepest slope, plus the opening's: max S' = 1.5 times f <= sqrt(dp) at full opening */
    const double slope = c->coefficient * (1.25 / sqrt(io->g->laminar_pressure_drop)
                         + 1.5 / c->openingPressure * sqrt(c->crackingPressure + c->openingPressure))
                       + leak;
    b->port_slope[CHECK_VALVE_PORT_A] = slope;
    b->port_slope[CHECK_VALVE_PORT_B] = slope;
}

/* Q(dp) = C S(z) f(dp) + leak dp, z = (dp - crackingPressure)/openingPressure:
 * Q'' = C (S'' f / o^2 + 2 S' f' / o + S f''). */
void check_valve_flow_curvature(const ComponentIO *io, const ComponentDirection *a, const ComponentDirection *b,
                                double *q2) {
    enum { A = CHECK_VALVE_PORT_A, B = CHECK_VALVE_PORT_B };
    const CheckValveParams *c = (const CheckValveParams *)io->par;
    const double dp = io->p[A] - io->p[B], o = c->openingPressure, lam = io->g->laminar_pressure_drop;
    const double z = (dp - c->crackingPressure) / o;
    double ds, df;
    const double s = smooth_step(z, &ds);
    const double f = orifice_flow(1.0, dp, lam, &df);
    const double Q2 = c->coefficient * (smooth_step_curvature(z) * f / (o * o) + 2.0 * ds * df / o
                                        + s * orifice_flow_second_derivative(1.0, dp, lam));
    two_port_curvature(q2, A, B, Q2 * (a->p[A] - a->p[B]) * (b->p[A] - b->p[B]));
}

/* The opening band: z = 0 at the cracking pressure, 1 fully open. */
void check_valve_switches(const ComponentIO *io, double *z) {
    const CheckValveParams *c = (const CheckValveParams *)io->par;
    const double dp = io->p[CHECK_VALVE_PORT_A] - io->p[CHECK_VALVE_PORT_B];
    z[0] = (dp - c->crackingPressure) / c->openingPressure;
}
