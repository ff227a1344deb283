#include <math.h>
#include "../orifice.h"
#include "valve43.h"

double valve_spool_command(double command_volts) {
    if (!(command_volts == command_volts)) return 0.0; /* NaN: closed */
    const double u = command_volts / VALVE_FULL_SCALE_COMMAND;
    return u > 1.0 ? 1.0 : (u < -1.0 ? -1.0 : u);
}

/* One edge from port i to port j: flow, and the conductance dQ/d(p_i - p_j). */
typedef struct { double Q, g; } Edge;

static Edge edge(double a, double leak, double p_from, double p_to, double dp_lam) {
    double d;
    Edge e;
    e.Q = orifice_flow(a, p_from - p_to, dp_lam, &d) + leak * (p_from - p_to);
    e.g = d + leak;
    return e;
}

/* Adds an edge from port i to port j into the flows and their Jacobian. */
static void add_edge(ComponentIO *io, int i, int j, Edge e) {
    io->q[i] -= e.Q;
    io->q[j] += e.Q;
    io->dq_dp[i][i] -= e.g; io->dq_dp[i][j] += e.g;
    io->dq_dp[j][j] -= e.g; io->dq_dp[j][i] += e.g;
}

/* The metering edges' Jacobian, d q[port] / d p[port]. */
static void valve43_jacobian(ComponentIO *io, Edge PA, Edge BT, Edge PB, Edge AT) {
    io->dq_dp[VALVE43_PORT_P][VALVE43_PORT_P] = -PA.g - PB.g;
    io->dq_dp[VALVE43_PORT_P][VALVE43_PORT_A] = PA.g;
    io->dq_dp[VALVE43_PORT_P][VALVE43_PORT_B] = PB.g;
    io->dq_dp[VALVE43_PORT_A][VALVE43_PORT_P] = PA.g;
    io->dq_dp[VALVE43_PORT_A][VALVE43_PORT_A] = -PA.g - AT.g;
    io->dq_dp[VALVE43_PORT_A][VALVE43_PORT_T] = AT.g;
    io->dq_dp[VALVE43_PORT_B][VALVE43_PORT_P] = PB.g;
    io->dq_dp[VALVE43_PORT_B][VALVE43_PORT_B] = -PB.g - BT.g;
    io->dq_dp[VALVE43_PORT_B][VALVE43_PORT_T] = BT.g;
    io->dq_dp[VALVE43_PORT_T][VALVE43_PORT_A] = AT.g;
    io->dq_dp[VALVE43_PORT_T][VALVE43_PORT_B] = BT.g;
    io->dq_dp[VALVE43_PORT_T][VALVE43_PORT_T] = -AT.g - BT.g;
    io->dq_dp[VALVE43_PORT_P][VALVE43_PORT_T] = 0.0; /* no edge joins these pairs */
    io->dq_dp[VALVE43_PORT_T][VALVE43_PORT_P] = 0.0;
    io->dq_dp[VALVE43_PORT_A][VALVE43_PORT_B] = 0.0;
    io->dq_dp[VALVE43_PORT_B][VALVE43_PORT_A] = 0.0;
}

void valve43_evaluate(ComponentIO *io) {
    const Valve43Params *v = (const Valve43Params *)io->par;
    const double dp_lam = io->g->laminar_pressure_drop;
    const double *p = io->p;
    double spool = io->x[VALVE43_STATE_SPOOL];
    io->dx[VALVE43_STATE_SPOOL] = (valve_spool_command(io->u[VALVE43_IN_U]) - spool) / v->timeConstant; /* eq. 17 */
    if (spool > 1.0) spool = 1.0;
    if (spool < -1.0) spool = -1.0;
    const double a_PA_BT = spool > 0.0 ? v->flowCoefficient * spool : 0.0; /* eq. 18 */
    const double a_PB_AT = spool < 0.0 ? -v->flowCoefficient * spool : 0.0;
    const double G = v->leakage > 0.0 ? v->leakage : 0.0;
    const Edge PA = edge(a_PA_BT, G, p[VALVE43_PORT_P], p[VALVE43_PORT_A], dp_lam);
    const Edge BT = edge(a_PA_BT, G, p[VALVE43_PORT_B], p[VALVE43_PORT_T], dp_lam);
    const Edge PB = edge(a_PB_AT, G, p[VALVE43_PORT_P], p[VALVE43_PORT_B], dp_lam);
    const Edge AT = edge(a_PB_AT, G, p[VALVE43_PORT_A], p[VALVE43_PORT_T], dp_lam);
    /* the net port flows, summed as (into A) = Q_PA - Q_AT, (from P) = Q_PA + Q_PB */
    io->q[VALVE43_PORT_P] = -(PA.Q + PB.Q);
    io->q[VALVE43_PORT_A] = PA.Q - AT.Q;
    io->q[VALVE43_PORT_B] = PB.Q - BT.Q;
    io->q[VALVE43_PORT_T] = BT.Q + AT.Q;
    if (io->jacobian) valve43_jacobian(io, PA, BT, PB, AT);
    const int centre = v->centre > 1.5 ? 2 : (v->centre > 0.5 ? 1 : 0); /* a checked whole number */
    if (centre != 0) {
        const double closing = 1.0 - fabs(spool) / v->centreWidth;
        const double a = closing > 0.0 ? v->flowCoefficient * v->centreOpening * closing : 0.0;
        if (centre == 1) {
            add_edge(io, VALVE43_PORT_P, VALVE43_PORT_T, edge(a, 0.0, p[VALVE43_PORT_P], p[VALVE43_PORT_T], dp_lam));
        } else {
            add_edge(io, VALVE43_PORT_A, VALVE43_PORT_T, edge(a, 0.0, p[VALVE43_PORT_A], p[VALVE43_PORT_T], dp_lam));
            add_edge(io, VALVE43_PORT_B, VALVE43_PORT_T, edge(a, 0.0, p[VALVE43_PORT_B], p[VALVE43_PORT_T], dp_lam));
        }
    }
    io->y[VALVE43_OUT_QA] = io->q[VALVE43_PORT_A];
    io->y[VALVE43_OUT_QB] = io->q[VALVE43_PORT_B];
    io->y[VALVE43_OUT_QP] = -io->q[VALVE43_PORT_P];
}

void valve43_bounds(const ComponentIO *io, ComponentBounds *b) {
    const Valve43Params *v = (const Valve43Params *)io->par;
    /* one metering edge open at a time, on the laminar blend at dp = 0 its steepest:
     * dQ/dp = 5 a / (4 sqrt(dp_lam)) (orifice.h), plus two leaking lands per port */
    const double laminar = 1.25 / sqrt(io->g->laminar_pressure_drop);
    const double edge = v->flowCoefficient * laminar + 2.0 * v->leakage;
    const int centre = v->centre > 1.5 ? 2 : (v->centre > 0.5 ? 1 : 0);
    const double c = centre != 0 ? v->flowCoefficient * v->centreOpening * laminar : 0.0;
    b->port_slope[VALVE43_PORT_P] = edge + (centre == 1 ? c : 0.0);
    b->port_slope[VALVE43_PORT_A] = edge + (centre == 2 ? c : 0.0);
    b->port_slope[VALVE43_PORT_B] = edge + (centre == 2 ? c : 0.0);
    b->port_slope[VALVE43_PORT_T] = edge + (centre == 1 ? c : 2.0 * c);
    b->state_rate[VALVE43_STATE_SPOOL] = 1.0 / v->timeConstant; /* eq. 17's eigenvalue -1/tau_v */
}
