#include <math.h>
#include "../orifice.h"
#include "orifice.h"
#include "two_port.h"

static double opening(const ComponentIO *io) {
    const OrificeParams *o = (const OrificeParams *)io->par;
    return orifice_turbulent_coefficient(o->dischargeCoefficient, o->area, io->g->oil.density);
}

void orifice_evaluate(ComponentIO *io) {
    double d;
    const double Q = orifice_flow(opening(io), io->p[ORIFICE_PORT_A] - io->p[ORIFICE_PORT_B],
                                  io->g->laminar_pressure_drop, &d);
    two_port_flow(io, ORIFICE_PORT_A, ORIFICE_PORT_B, Q, d);
    io->y[ORIFICE_OUT_Q] = Q;
}

/* Q from A to B: dQ/dp_A = -d q[A]/dp_A. */
void orifice_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    J->dy_dp[ORIFICE_OUT_Q][ORIFICE_PORT_A] = -io->dq_dp[ORIFICE_PORT_A][ORIFICE_PORT_A];
    J->dy_dp[ORIFICE_OUT_Q][ORIFICE_PORT_B] = -io->dq_dp[ORIFICE_PORT_A][ORIFICE_PORT_B];
}

void orifice_bounds(const ComponentIO *io, ComponentBounds *b) {
    const double slope = 1.25 * opening(io) / sqrt(io->g->laminar_pressure_drop);
    b->port_slope[ORIFICE_PORT_A] = slope;
    b->port_slope[ORIFICE_PORT_B] = slope;
}

/* Q(dp_AB): Q'' da db (orifice.h). */
void orifice_flow_curvature(const ComponentIO *io, const ComponentDirection *a, const ComponentDirection *b,
                            double *q2) {
    enum { A = ORIFICE_PORT_A, B = ORIFICE_PORT_B };
    const double c = orifice_flow_second_derivative(opening(io), io->p[A] - io->p[B], io->g->laminar_pressure_drop);
    two_port_curvature(q2, A, B, c * (a->p[A] - a->p[B]) * (b->p[A] - b->p[B]));
}
