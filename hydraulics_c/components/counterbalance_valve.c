#include <math.h>
#include "../orifice.h"
#include "../smooth.h"
#include "leakage.h"
#include "counterbalance_valve.h"

enum { L = COUNTERBALANCE_VALVE_PORT_LOAD, V = COUNTERBALANCE_VALVE_PORT_VALVE, P = COUNTERBALANCE_VALVE_PORT_PILOT };

void counterbalance_valve_evaluate(ComponentIO *io) {
    const CounterbalanceValveParams *c = (const CounterbalanceValveParams *)io->par;
    const double leak = leakage_at_temperature(c->leakage, io->g);
    const double p_load = io->p[L], p_valve = io->p[V], p_pilot = io->p[P];
    const double dp = p_valve - p_load;
    double dsc, dsm, df;
    const double sc = smooth_step((dp - c->checkCracking) / c->checkOpening, &dsc);
    const double drive = (p_load - p_valve) + c->pilotRatio * (p_pilot - p_valve) - c->setting;
    const double sm = smooth_step(drive / c->openingPressure, &dsm);
    const double a = c->checkCoefficient * sc + c->coefficient * sm;
    const double f = orifice_flow(1.0, dp, io->g->laminar_pressure_drop, &df); /* law per unit opening */
    const double Q = a * f + leak * dp;
    /* d(opening)/d(pressures) */
    const double ka = c->checkCoefficient * dsc / c->checkOpening, km = c->coefficient * dsm / c->openingPressure;
    const double da_dload = -ka + km, da_dvalve = ka - km * (1.0 + c->pilotRatio), da_dpilot = km * c->pilotRatio;
    const double dQ_dload = -a * df + f * da_dload - leak;
    const double dQ_dvalve = a * df + f * da_dvalve + leak;
    const double dQ_dpilot = f * da_dpilot;
    io->q[L] = Q;
    io->q[V] = -Q;
    io->q[P] = 0.0; /* the pilot senses, no flow */
    io->dq_dp[P][L] = io->dq_dp[P][V] = io->dq_dp[P][P] = 0.0;
    io->dq_dp[L][L] = dQ_dload; io->dq_dp[L][V] = dQ_dvalve; io->dq_dp[L][P] = dQ_dpilot;
    io->dq_dp[V][L] = -dQ_dload; io->dq_dp[V][V] = -dQ_dvalve; io->dq_dp[V][P] = -dQ_dpilot;
    io->y[COUNTERBALANCE_VALVE_OUT_Q] = Q;
    io->y[COUNTERBALANCE_VALVE_OUT_OPENING] = sm;
}

/* Q = q[load] (its slope is the port flows'); the metering opening sm(drive) with
 * drive = (p_load - p_valve) + pilotRatio (p_pilot - p_valve) - setting. */
void counterbalance_valve_jacobian(const ComponentIO *io, ComponentJacobian *J) {
    const CounterbalanceValveParams *c = (const CounterbalanceValveParams *)io->par;
    const double drive = (io->p[L] - io->p[V]) + c->pilotRatio * (io->p[P] - io->p[V]) - c->setting;
    double dsm;
    smooth_step(drive / c->openingPressure, &dsm);
    const double k = dsm / c->openingPressure;
    for (int j = 0; j < 3; j++) J->dy_dp[COUNTERBALANCE_VALVE_OUT_Q][j] = io->dq_dp[L][j];
    J->dy_dp[COUNTERBALANCE_VALVE_OUT_OPENING][L] = k;
    J->dy_dp[COUNTERBALANCE_VALVE_OUT_OPENING][V] = -k * (1.0 + c->pilotRatio);
    J->dy_dp[COUNTERBALANCE_VALVE_OUT_OPENING][P] = k * c->pilotRatio;
}

void counterbalance_valve_bounds(const ComponentIO *io, ComponentBounds *b) {
    const CounterbalanceValveParams *c = (const CounterbalanceValveParams *)io->par;
    const double leak = leakage_at_temperature(c->leakage, io->g);
    /* orifice slope of both paths, plus the openings' slopes (max S' = 1.5) times f, with
     * |dp| at most the setting plus the opening range while the metering path moves */
    const double laminar = 1.25 / sqrt(io->g->laminar_pressure_drop);
    const double slope = (c->checkCoefficient + c->coefficient) * laminar
                       + 1.5 * c->checkCoefficient / c->checkOpening * sqrt(c->checkCracking + c->checkOpening)
                       + 1.5 * c->coefficient * (1.0 + c->pilotRatio) / c->openingPressure
                             * sqrt(c->setting + c->openingPressure)
                       + leak;
    b->port_slope[L] = slope;
    b->port_slope[V] = slope;
}

/* Q = a(p) f(dp) + leak dp, dp = p_valve - p_load, a = Cc Sc(zc) + Cm Sm(zm),
 * zc = (dp - checkCracking)/checkOpening, zm = drive/openingPressure (drive linear in p):
 * Q2 = a2 f + f' (da[a] ddp[b] + da[b] ddp[a]) + a f'' ddp[a] ddp[b],
 * da[d] = Cc Sc' dzc[d] + Cm Sm' dzm[d], a2 = Cc Sc'' dzc[a] dzc[b] + Cm Sm'' dzm[a] dzm[b]. */
void counterbalance_valve_flow_curvature(const ComponentIO *io, const ComponentDirection *a,
                                         const ComponentDirection *b, double *q2) {
    const CounterbalanceValveParams *c = (const CounterbalanceValveParams *)io->par;
    const double lam = io->g->laminar_pressure_drop, *p = io->p;
    const double dp = p[V] - p[L];
    const double zc = (dp - c->checkCracking) / c->checkOpening;
    const double zm = ((p[L] - p[V]) + c->pilotRatio * (p[P] - p[V]) - c->setting) / c->openingPressure;
    double dsc, dsm, df;
    const double sc = smooth_step(zc, &dsc), sm = smooth_step(zm, &dsm);
    const double f = orifice_flow(1.0, dp, lam, &df), f2 = orifice_flow_second_derivative(1.0, dp, lam);
    const double ddp_a = a->p[V] - a->p[L], ddp_b = b->p[V] - b->p[L];
    const double dzc_a = ddp_a / c->checkOpening, dzc_b = ddp_b / c->checkOpening;
    const double dzm_a = ((a->p[L] - a->p[V]) + c->pilotRatio * (a->p[P] - a->p[V])) / c->openingPressure;
    const double dzm_b = ((b->p[L] - b->p[V]) + c->pilotRatio * (b->p[P] - b->p[V])) / c->openingPressure;
    const double Cc = c->checkCoefficient, Cm = c->coefficient;
    const double open = Cc * sc + Cm * sm;
    const double da_a = Cc * dsc * dzc_a + Cm * dsm * dzm_a, da_b = Cc * dsc * dzc_b + Cm * dsm * dzm_b;
    const double a2 = Cc * smooth_step_curvature(zc) * dzc_a * dzc_b + Cm * smooth_step_curvature(zm) * dzm_a * dzm_b;
    const double Q2 = a2 * f + df * (da_a * ddp_b + da_b * ddp_a) + open * f2 * ddp_a * ddp_b;
    q2[L] = Q2;
    q2[V] = -Q2;
    q2[P] = 0.0;
}

/* Its two bands: the free-flow check's opening and the pilot-driven metering opening. */
void counterbalance_valve_switches(const ComponentIO *io, double *z) {
    const CounterbalanceValveParams *c = (const CounterbalanceValveParams *)io->par;
    const double p_load = io->p[L], p_valve = io->p[V], p_pilot = io->p[P];
    z[0] = (p_valve - p_load - c->checkCracking) / c->checkOpening;
    z[1] = ((p_load - p_valve) + c->pilotRatio * (p_pilot - p_valve) - c->setting) / c->openingPressure;
}
