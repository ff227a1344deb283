#include <math.h>
#include <stddef.h>
#include "integrator.h"

static double volume_min(const CylinderParams *c, int side_A) {
    return side_A ? c->dead_volume_A + c->hose_volume_A : c->dead_volume_B + c->hose_volume_B;
}

double jib_stiffest_mode(const JibCircuitParams *par, JibStiffestMode *mode) {
    const double beta = par->oil.bulk_modulus;
    const double laminar_slope = 1.25 / sqrt(par->laminar_pressure_drop); /* times opening a */
    double lambda = 0.0;
    JibStiffestMode which = JIB_STIFFEST_CHAMBER;
    const ActuatorParams *acts[2] = { &par->lift, &par->tilt };
    for (int k = 0; k < 2; k++) {
        const ValveParams *v = &acts[k]->valve;
        const double slope = v->flow_coefficient * laminar_slope + 2.0 * v->leakage_conductance;
        for (int side = 0; side < 2; side++) {
            const double l = beta / volume_min(&acts[k]->cylinder, side == 0) * slope;
            if (l > lambda) { lambda = l; which = JIB_STIFFEST_CHAMBER; }
        }
        /* spool, seed 001 eq. 17: dU/dt = (U_cmd - U)/tau_v has the eigenvalue -1/tau_v */
        const double l_spool = 1.0 / v->time_constant;
        if (l_spool > lambda) { lambda = l_spool; which = k == 0 ? JIB_STIFFEST_LIFT_SPOOL : JIB_STIFFEST_TILT_SPOOL; }
    }
    if (lround(par->supply_node.method) == SMALL_VOLUME_LUMPED) {
        const double slope = laminar_slope * (par->supply.throttle_coefficient
                             + par->lift.valve.flow_coefficient + par->tilt.valve.flow_coefficient)
                           + par->supply.relief_conductance
                           + 2.0 * (par->lift.valve.leakage_conductance + par->tilt.valve.leakage_conductance);
        const double l = beta / par->supply_node.volume * slope;
        if (l > lambda) { lambda = l; which = JIB_STIFFEST_SUPPLY_NODE; }
    }
    if (mode) *mode = which;
    return lambda;
}

double jib_stiffest_eigenvalue(const JibCircuitParams *par) {
    return jib_stiffest_mode(par, NULL);
}

/* The inputs tau after the step start (integrator.h): strokes moving with
 * constant acceleration a, valve commands with constant rate du (the spool's
 * eq. 17 saturates u(t) at +-10 V downstream, in valve_spool_command). der(x)
 * is deliberately not read: v is the stroke rate. */
static void inputs_at(const JibCircuitInputs *in, const JibInputDerivatives *a, double tau,
                      JibCircuitInputs *out) {
    *out = *in;
    out->lift.x = in->lift.x + (in->lift.v + 0.5 * a->lift_v * tau) * tau;
    out->lift.v = in->lift.v + a->lift_v * tau;
    out->lift.u = in->lift.u + a->lift_u * tau;
    out->tilt.x = in->tilt.x + (in->tilt.v + 0.5 * a->tilt_v * tau) * tau;
    out->tilt.v = in->tilt.v + a->tilt_v * tau;
    out->tilt.u = in->tilt.u + a->tilt_u * tau;
}

static int all_finite(const double *y) {
    for (int i = 0; i < JIB_N_STATES; i++) if (!isfinite(y[i])) return 0;
    return 1;
}

static void clamp_state(const JibCircuitParams *par, double *y) {
    const double fl = par->oil.cavitation_pressure;
    static const int pressures[] = { 0, 1, 3, 4, 6 };
    for (int i = 0; i < 5; i++) if (y[pressures[i]] < fl) y[pressures[i]] = fl;
    if (y[2] > 1.0) y[2] = 1.0; else if (y[2] < -1.0) y[2] = -1.0;
    if (y[5] > 1.0) y[5] = 1.0; else if (y[5] < -1.0) y[5] = -1.0;
}

/* One stage: rates at (tau, y). The supply node root found here is written
 * back into y[6] in singular-perturbation mode (warm start for the next stage). */
static int stage(const JibCircuitParams *par, const JibCircuitInputs *in, const JibInputDerivatives *a,
                 double tau, double *y, double *dy, JibCircuitOutputs *out) {
    JibCircuitInputs at;
    JibCircuitState s, r;
    inputs_at(in, a, tau, &at);
    jib_state_from_vector(&s, y);
    int status = jib_circuit_evaluate(par, &at, &s, &r, out);
    y[6] = s.supply_p;
    jib_state_to_vector(&r, dy);
    return status;
}

int jib_integrate(const JibCircuitParams *par, const JibCircuitInputs *in,
                  const JibInputDerivatives *in_der, JibCircuitState *state, double h, double internal_step,
                  JibCircuitState *rate_end, JibCircuitOutputs *out_end) {
    static const JibInputDerivatives held = { 0.0 }; /* every input held */
    const JibInputDerivatives *a = in_der ? in_der : &held;
    double y[JIB_N_STATES], k1[JIB_N_STATES], k2[JIB_N_STATES], k3[JIB_N_STATES],
           k4[JIB_N_STATES], tmp[JIB_N_STATES];
    JibCircuitOutputs out;
    int solve_failed = 0;
    jib_state_to_vector(state, y);

    long n_full = (long)floor(h / internal_step);
    double rest = h - (double)n_full * internal_step;
    /* a remainder below 1e-9 of a sub-step is rounding: absorb it in the last step */
    if (rest < 1e-9 * internal_step && n_full > 0) { n_full--; rest += internal_step; }
    const long n_steps = n_full + (rest > 0.0 ? 1 : 0);

    for (long k = 0; k < n_steps; k++) {
        const double t0 = (double)k * internal_step;
        const double t1 = (k + 1 == n_steps) ? h : (double)(k + 1) * internal_step;
        const double dt = t1 - t0;
        solve_failed |= stage(par, in, a, t0, y, k1, &out) != 0;
        for (int i = 0; i < JIB_N_STATES; i++) tmp[i] = y[i] + 0.5 * dt * k1[i];
        solve_failed |= stage(par, in, a, t0 + 0.5 * dt, tmp, k2, &out) != 0;
        for (int i = 0; i < JIB_N_STATES; i++) tmp[i] = y[i] + 0.5 * dt * k2[i];
        solve_failed |= stage(par, in, a, t0 + 0.5 * dt, tmp, k3, &out) != 0;
        for (int i = 0; i < JIB_N_STATES; i++) tmp[i] = y[i] + dt * k3[i];
        solve_failed |= stage(par, in, a, t1, tmp, k4, &out) != 0;
        for (int i = 0; i < JIB_N_STATES; i++)
            tmp[i] = y[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        tmp[6] = (lround(par->supply_node.method) == SMALL_VOLUME_SINGULAR_PERTURBATION) ? y[6] : tmp[6];
        if (!all_finite(tmp)) {
            jib_state_from_vector(state, y);
            return -2;
        }
        clamp_state(par, tmp);
        for (int i = 0; i < JIB_N_STATES; i++) y[i] = tmp[i];
    }
    /* rates and outputs at the end of the step (also sets the node root) */
    solve_failed |= stage(par, in, a, h, y, k1, &out) != 0;
    jib_state_from_vector(state, y);
    jib_state_from_vector(rate_end, k1);
    *out_end = out;
    return solve_failed ? 1 : 0;
}
