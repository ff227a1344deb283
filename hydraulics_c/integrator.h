/* Co-simulation integrator of the jib circuit: doStep(h) by fixed RK4 sub-steps.
 *
 * Inputs over a macro step as the co-simulation master gives them at t_k, with
 * the first time-derivatives it may send (fmi2SetRealInputDerivatives; 0 unless
 * sent), tau = t - t_k: the valve commands move as u(t) = u_k + du tau (du = 0:
 * held), the cylinder stroke with the given rate and the rate's derivative a:
 *   x(t) = x_k + v_k tau + a tau^2 / 2,   v(t) = v_k + a tau,
 * so the chamber volumes V(x(t)) and the dV/dt = A v(t) used in eq. 11 are
 * consistent inside the step, and the friction is evaluated at v(t). With
 * a = 0 the rate is held (first order in the macro step for a motion that
 * accelerates); with a = (v_{k+1} - v_k)/H the motion is second order. Sub-steps are
 * internal_step long, the last one shortened to land exactly on t + h (sub-step
 * ends are computed as t + k*internal_step, not accumulated). After every
 * sub-step the pressures are clamped to the cavitation floor and the spools to
 * [-1, 1]; a non-finite state is reported as an error, never returned.
 *
 * Default internal step 2.5e-4 s, from the stiffest eigenvalue of the default
 * circuit (jib_stiffest_eigenvalue below): a chamber at its smallest volume
 * (piston on the stop: V = V_dead + V_hose = 2e-5 + 1.2e-4 m3 for lift), pure oil
 * modulus beta_l = 1.6 GPa (an upper bound of beta_e for every oil model) and the
 * steepest valve-flow slope, on the laminar blend at dp = 0,
 * dQ/dp = 5 C_v/(4 sqrt(dp_lam)) = 1.25 * 3.984e-8 / sqrt(2e5) = 1.11e-10 m3/(s Pa):
 *   |lambda| = beta_l/V dQ/dp = 1.6e9 / 1.4e-4 * 1.11e-10 ~ 1.3e3 1/s.
 * RK4 is stable for h |lambda| < 2.78, i.e. h < 2.2 ms; with h = 2.5e-4 s,
 * h |lambda| = 0.32 even in that worst case, the RK4 error per step of that mode,
 * (h lambda)^5/120 ~ 3e-5, is negligible, and a 1 ms macro step costs 4 sub-steps.
 * Measured (the scene of tests/test_hydraulics_circuit.py, rk4_scene): 0.1 s of an
 * opening valve with a moving rod, against a 3.125e-5 s reference, the chamber-pressure
 * error at 0.1 s is 3e-2 Pa at h = 1 ms and 1e-4 Pa at 2.5e-4 s (largest along the run:
 * 0.45 Pa and 1.7e-3 Pa), shrinking 16x per halving. The spools (1/tau_v = 10 1/s by default)
 * are far slower, but a fast valve is a mode of its own: tau_v = 1e-4 s needs h < 2.78e-4 s
 * (before it was in the bound, h = 1 ms drove a +5 V spool to -1, clamped, silently). In
 * singular-perturbation mode the supply node adds no eigenvalue; in lumped mode
 * with the default 1 cm3 node it adds ~1.3e6 1/s and needs h < ~2 us, which
 * model_do_step checks and reports.
 */
#ifndef HYDRAULICS_INTEGRATOR_H
#define HYDRAULICS_INTEGRATOR_H

#include "jib_circuit.h"

#define RK4_STABILITY_LIMIT 2.78 /* |h lambda| on the negative real axis */

typedef struct {
    double internal_step; /* RK4 sub-step [s] */
} SolverParams;

/* First time-derivatives of the inputs over a co-simulation step (the table's
 * derivative_field of each input; 0, the start value, holds the input):
 * - lift_v, tilt_v: stroke accelerations [m/s2], move the rate and the stroke;
 * - lift_u, tilt_u: valve command rates [V/s], u(t) = u_k + du tau (saturated at
 *   +-10 V by valve_spool_command, as a held command is; seed 001 eq. 17);
 * - lift_x, tilt_x: accepted and stored so an importer may send derivatives for
 *   every continuous input, but NOT used: the stroke rate is the input v by
 *   definition, and the stroke follows x_k + v_k tau + a tau^2/2 whatever der(x)
 *   says (x and dV/dt stay consistent with one rate). */
typedef struct {
    double lift_v; /* d(lift.v)/dt [m/s2] */
    double tilt_v; /* d(tilt.v)/dt [m/s2] */
    double lift_u; /* d(lift.u)/dt [V/s] */
    double tilt_u; /* d(tilt.u)/dt [V/s] */
    double lift_x; /* d(lift.x)/dt [m/s], stored, unused */
    double tilt_x; /* d(tilt.x)/dt [m/s], stored, unused */
} JibInputDerivatives;

/* Upper bound of |lambda| [1/s] over the circuit's modes: each volume's beta_l/V_min
 * times the steepest flow slope into it (lumped supply node included when
 * supply_node.method is lumped), and each spool's 1/tau_v. */
double jib_stiffest_eigenvalue(const JibCircuitParams *par);

/* Which mode sets that bound (for the refusal message). */
typedef enum {
    JIB_STIFFEST_CHAMBER, JIB_STIFFEST_LIFT_SPOOL, JIB_STIFFEST_TILT_SPOOL, JIB_STIFFEST_SUPPLY_NODE
} JibStiffestMode;
double jib_stiffest_mode(const JibCircuitParams *par, JibStiffestMode *mode);

/* Advances state from t_k to t_k + h with inputs in (x_k, v_k, u_k) and the
 * input derivatives in_der (NULL: zero), leaves the rates and outputs at t_k + h
 * (with x = x_k + v_k h + a h^2/2, v = v_k + a h, u = u_k + du h) in rate_end/out_end.
 * Returns 0, 1 if the supply-node solve failed somewhere (result still finite),
 * or -2 if a state became non-finite (state left at its last finite value). */
int jib_integrate(const JibCircuitParams *par, const JibCircuitInputs *in,
                  const JibInputDerivatives *in_der, JibCircuitState *state, double h, double internal_step,
                  JibCircuitState *rate_end, JibCircuitOutputs *out_end);

#endif
