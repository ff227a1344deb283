/* A flow Q from port a to port b of a component, with its conductance
 * g = dQ/d(p_a - p_b): the flows into both ports' nodes and their 2x2 Jacobian.
 * Shared by the components whose only flow is one such path (orifice, relief and
 * check valves, pump, motor). */
#ifndef HYDRAULICS_COMPONENT_TWO_PORT_H
#define HYDRAULICS_COMPONENT_TWO_PORT_H
#include "component_types.h"

static inline void two_port_flow(ComponentIO *io, int a, int b, double Q, double g) {
    io->q[a] = -Q;
    io->q[b] = Q;
    io->dq_dp[a][a] = -g;
    io->dq_dp[a][b] = g;
    io->dq_dp[b][a] = g;
    io->dq_dp[b][b] = -g;
}

/* The flows' second derivative of such a path, Q2 = the second derivative of Q along the
 * two directions. */
static inline void two_port_curvature(double *q2, int a, int b, double Q2) {
    q2[a] = -Q2;
    q2[b] = Q2;
}

#endif
