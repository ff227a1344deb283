#include <math.h>
#include "../orifice.h"
#include "../smooth.h"
#include "shuttle_valve.h"

enum { A = SHUTTLE_VALVE_PORT_A, B = SHUTTLE_VALVE_PORT_B, C = SHUTTLE_VALVE_PORT_C };

/* The library's pressures stay below this (the largest cracking pressure a relief takes): it
 * bounds the orifice law's value sqrt|dp| in the stiffness bound. */
#define SHUTTLE_PRESSURE_RANGE 1e8

void shuttle_valve_evaluate(ComponentIO *io) {
    const ShuttleValveParams *v = (const ShuttleValveParams *)io->par;
    const double *p = io->p, w = v->switchingPressure, K = v->coefficient, dp_lam = io->g->laminar_pressure_drop;
    double ds, dfa, dfb;
    const double s = smooth_step((p[A] - p[B]) / w + 0.5, &ds);
    const double fa = orifice_flow(1.0, p[A] - p[C], dp_lam, &dfa); /* the law per unit opening */
    const double fb = orifice_flow(1.0, p[B] - p[C], dp_lam, &dfb);
    const double Qa = K * s * fa, Qb = K * (1.0 - s) * fb;
    io->q[A] = -Qa;
    io->q[B] = -Qb;
    io->q[C] = Qa + Qb;
    /* d Qa and d Qb by p_A, p_B, p_C (ds/dp_A = ds/w, ds/dp_B = -ds/w) */
    const double ka = K * fa * ds / w, kb = K * fb * ds / w;
    const double dQa[3] = {K * s * dfa + ka, -ka, -K * s * dfa};
    const double dQb[3] = {-kb, K * (1.0 - s) * dfb + kb, -K * (1.0 - s) * dfb};
    for (int j = 0; j < 3; j++) {
        io->dq_dp[A][j] = -dQa[j];
        io->dq_dp[B][j] = -dQb[j];
        io->dq_dp[C][j] = dQa[j] + dQb[j];
    }
    io->y[SHUTTLE_VALVE_OUT_Q] = Qa + Qb;
    io->y[SHUTTLE_VALVE_OUT_POSITION] = s;
}

/* Q = q[C] (its slope is the port flows'); the position s((p_A - p_B)/w + 1/2). */
void shuttle_valve_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    const ShuttleValveParams *v = (const ShuttleValveParams *)io->par;
    const double w = v->switchingPressure;
    double ds;
    smooth_step((io->p[A] - io->p[B]) / w + 0.5, &ds);
    for (int j = 0; j < 3; j++) J->dy_dp[SHUTTLE_VALVE_OUT_Q][j] = io->dq_dp[C][j];
    J->dy_dp[SHUTTLE_VALVE_OUT_POSITION][A] = ds / w;
    J->dy_dp[SHUTTLE_VALVE_OUT_POSITION][B] = -ds / w;
}

void shuttle_valve_bounds(const ComponentIO *io, ComponentBounds *b) {
    const ShuttleValveParams *v = (const ShuttleValveParams *)io->par;
    /* the orifice's steepest slope at full opening, plus the ball's (max S' = 1.5) times f */
    const double laminar = 1.25 / sqrt(io->g->laminar_pressure_drop);
    const double moving = 1.5 / v->switchingPressure * sqrt(SHUTTLE_PRESSURE_RANGE);
    b->port_slope[A] = v->coefficient * (laminar + moving);
    b->port_slope[B] = v->coefficient * (laminar + moving);
    b->port_slope[C] = v->coefficient * laminar;
}

/* Qa = K S(z) fa(p_A - p_C), Qb = K (1 - S(z)) fb(p_B - p_C), z = (p_A - p_B)/w + 1/2: the
 * second derivatives of the products along a and b. */
void shuttle_valve_flow_curvature(const ComponentIO *io, const ComponentDirection *a, const ComponentDirection *b,
                                  double *q2) {
    const ShuttleValveParams *v = (const ShuttleValveParams *)io->par;
    const double *p = io->p, w = v->switchingPressure, K = v->coefficient, lam = io->g->laminar_pressure_drop;
    const double z = (p[A] - p[B]) / w + 0.5;
    double ds, dfa, dfb;
    const double s = smooth_step(z, &ds), s2 = smooth_step_curvature(z);
    const double fa = orifice_flow(1.0, p[A] - p[C], lam, &dfa), fb = orifice_flow(1.0, p[B] - p[C], lam, &dfb);
    const double fa2 = orifice_flow_second_derivative(1.0, p[A] - p[C], lam);
    const double fb2 = orifice_flow_second_derivative(1.0, p[B] - p[C], lam);
    const double dz_a = (a->p[A] - a->p[B]) / w, dz_b = (b->p[A] - b->p[B]) / w;
    const double da_a = a->p[A] - a->p[C], da_b = b->p[A] - b->p[C];
    const double db_a = a->p[B] - a->p[C], db_b = b->p[B] - b->p[C];
    const double Qa2 = K * (s2 * dz_a * dz_b * fa + ds * dfa * (dz_a * da_b + dz_b * da_a) + s * fa2 * da_a * da_b);
    const double Qb2 = K * (-s2 * dz_a * dz_b * fb - ds * dfb * (dz_a * db_b + dz_b * db_a)
                            + (1.0 - s) * fb2 * db_a * db_b);
    q2[A] = -Qa2;
    q2[B] = -Qb2;
    q2[C] = Qa2 + Qb2;
}

/* The switching band: z = 0 and 1 at p_A - p_B = -/+ switchingPressure / 2. */
void shuttle_valve_switches(const ComponentIO *io, double *z) {
    const ShuttleValveParams *v = (const ShuttleValveParams *)io->par;
    z[0] = (io->p[A] - io->p[B]) / v->switchingPressure + 0.5;
}
