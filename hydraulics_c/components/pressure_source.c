#include <math.h>
#include <stdio.h>
#include "../orifice.h"
#include "pressure_source.h"

void pressure_source_evaluate(ComponentIO *io) {
    const PressureSourceParams *s = (const PressureSourceParams *)io->par;
    double d;
    const double Q = orifice_flow(s->throttleCoefficient, s->p - io->p[PRESSURE_SOURCE_PORT_P],
                                  io->g->laminar_pressure_drop, &d);
    io->q[PRESSURE_SOURCE_PORT_P] = Q;
    io->dq_dp[PRESSURE_SOURCE_PORT_P][PRESSURE_SOURCE_PORT_P] = -d;
    io->y[PRESSURE_SOURCE_OUT_Q] = Q;
}

/* Q = orifice(p_source - p): its output's slope is the port flow's. */
void pressure_source_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    J->dy_dp[PRESSURE_SOURCE_OUT_Q][PRESSURE_SOURCE_PORT_P] = io->dq_dp[PRESSURE_SOURCE_PORT_P][PRESSURE_SOURCE_PORT_P];
}

void pressure_source_bounds(const ComponentIO *io, ComponentBounds *b) {
    const PressureSourceParams *s = (const PressureSourceParams *)io->par;
    b->port_slope[PRESSURE_SOURCE_PORT_P] = 1.25 * s->throttleCoefficient / sqrt(io->g->laminar_pressure_drop);
}

double pressure_source_source_pressure(const void *par) {
    return ((const PressureSourceParams *)par)->p;
}

int pressure_source_check(const ComponentIO *io, const char *const *par, const char *const *in, char *msg, size_t len) {
    const PressureSourceParams *s = (const PressureSourceParams *)io->par;
    (void)in;
    if (!(s->p > io->g->tank_pressure)) {
        snprintf(msg, len, "%s = %g Pa must exceed tank.p = %g Pa", par[PRESSURE_SOURCE_PAR_P], s->p, io->g->tank_pressure);
        return 1;
    }
    return 0;
}

/* q = Q(p_source - p): q'' = Q'' (the sign of d(-p) squares away). */
void pressure_source_flow_curvature(const ComponentIO *io, const ComponentDirection *a,
                                    const ComponentDirection *b, double *q2) {
    const PressureSourceParams *s = (const PressureSourceParams *)io->par;
    enum { P = PRESSURE_SOURCE_PORT_P };
    q2[P] = orifice_flow_second_derivative(s->throttleCoefficient, s->p - io->p[P], io->g->laminar_pressure_drop)
          * a->p[P] * b->p[P];
}
