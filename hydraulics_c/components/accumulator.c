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

/* Compliance C = S V0 (p0/p)^(1/n) / (n p): dC/dp = (S'/cornerWidth - S (1 + 1/n) / p) V0 (p0/p)^(1/n) / (n p);
 * above p0 the oil volume V0 - V_g has the slope V_g / (n p) and the gas pressure 1, below both 0. */
void accumulator_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    const AccumulatorParams *a = (const AccumulatorParams *)io->par;
    const double p = io->p[ACCUMULATOR_PORT_A];
    const double p0 = a->prechargePressure, n = a->polytropicIndex;
    double ds;
    const double s = smooth_step((p - p0) / a->cornerWidth + 0.5, &ds);
    const double c0 = a->gasVolume * pow(p0 / p, 1.0 / n) / (n * p);
    J->dcompliance_dp[ACCUMULATOR_PORT_A] = (ds / a->cornerWidth - s * (1.0 + 1.0 / n) / p) * c0;
    if (p > p0) {
        const double gas = a->gasVolume * pow(p0 / p, 1.0 / n);
        J->dy_dp[ACCUMULATOR_OUT_OILVOLUME][ACCUMULATOR_PORT_A] = gas / (n * p);
        J->dy_dp[ACCUMULATOR_OUT_GASPRESSURE][ACCUMULATOR_PORT_A] = 1.0;
    }
}

void accumulator_bounds(const ComponentIO *io, ComponentBounds *b) {
    (void)io; /* storage only lowers the node's eigenvalue: nothing to add */
    (void)b;
}

/* no flow: its storage enters its node as compliance: no second derivative. */
void accumulator_flow_curvature(const ComponentIO *io, const ComponentDirection *a, const ComponentDirection *b,
                                double *q2) {
    (void)io;
    (void)a;
    (void)b;
    for (int k = 0; k < 1; k++) q2[k] = 0.0;
}
