#include <math.h>
#include "../smooth.h"
#include "accumulator.h"

void accumulator_evaluate(ComponentIO *io) {
    const AccumulatorParams *a = (const AccumulatorParams *)io->par;
    const double p = io->p[ACCUMULATOR_PORT_A];
    const double p0 = a->prechargePressure, n = a->polytropicIndex;
    const double above = p > p0 ? p : p0;
    const double gas = a->gasVolume * pow(p0 / above, 1.0 / n); /* p V^n = p0 V0^n */
    const double s = smooth_step((p - p0) / a->cornerWidth + 0.5, NULL);
    io->q[ACCUMULATOR_PORT_A] = 0.0; /* its storage enters the node as compliance, not as a flow */
    io->dq_dp[ACCUMULATOR_PORT_A][ACCUMULATOR_PORT_A] = 0.0;
    io->compliance[ACCUMULATOR_PORT_A] = s * a->gasVolume * pow(p0 / p, 1.0 / n) / (n * p);
    io->y[ACCUMULATOR_OUT_OILVOLUME] = a->gasVolume - gas;
    io->y[ACCUMULATOR_OUT_GASPRESSURE] = above;
}

void accumulator_bounds(const ComponentIO *io, ComponentBounds *b) {
    (void)io; /* storage only lowers the node's eigenvalue: nothing to add */
    (void)b;
}
