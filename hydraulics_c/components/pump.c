#include <math.h>
#include "pump.h"
#include "two_port.h"

#define TWO_PI 6.283185307179586

void pump_evaluate(ComponentIO *io) {
    const PumpParams *p = (const PumpParams *)io->par;
    const double dp = io->p[PUMP_PORT_P] - io->p[PUMP_PORT_S];
    const double Q = p->displacement * io->u[PUMP_IN_SPEED] / TWO_PI - p->leakage * dp;
    two_port_flow(io, PUMP_PORT_S, PUMP_PORT_P, Q, p->leakage); /* dQ/d(p_S - p_P) = leakage */
    io->y[PUMP_OUT_Q] = Q;
    io->y[PUMP_OUT_T] = p->displacement * dp / TWO_PI;
}

void pump_bounds(const ComponentIO *io, ComponentBounds *b) {
    const PumpParams *p = (const PumpParams *)io->par;
    b->port_slope[PUMP_PORT_S] = p->leakage;
    b->port_slope[PUMP_PORT_P] = p->leakage;
}
