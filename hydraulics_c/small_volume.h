/* A small hydraulic volume: lumped ODE or singular perturbation (seed 000).
 *
 * Lumped (seed 001 eq. 11, rigid volume): dp/dt = beta_e(p)/V * sum Q(p).
 * For a small V the eigenvalue lambda = (beta/V) d(sum Q)/dp is huge (for
 * V = 1 cm3, beta = 1.6 GPa and the default supply throttle in its laminar
 * region, lambda ~ -1e6 1/s, so explicit RK4 needs h < 2.8/|lambda| ~ 3 us).
 * Singular perturbation: with eps = V/beta -> 0 the ODE becomes the algebraic
 * flow balance 0 = sum Q(p). sum Q is monotone decreasing in p, so on a bracket
 * [p_low, p_high] with sum Q(p_low) >= 0 >= sum Q(p_high) the root is unique and
 * a safeguarded Newton (bisection whenever Newton would leave the bracket) finds it.
 */
#ifndef HYDRAULICS_SMALL_VOLUME_H
#define HYDRAULICS_SMALL_VOLUME_H

enum { SMALL_VOLUME_LUMPED = 0, SMALL_VOLUME_SINGULAR_PERTURBATION = 1 };

typedef struct {
    double volume; /* V [m3] */
    double method; /* SMALL_VOLUME_LUMPED or SMALL_VOLUME_SINGULAR_PERTURBATION */
} SmallVolumeParams;

/* Net inflow sum Q(p) [m3/s] into the volume at pressure p; *dsum_dp its slope. */
typedef double (*FlowBalance)(void *context, double p, double *dsum_dp);

/* Root of balance(p) = 0 on [p_low, p_high] starting from p_guess. Returns the
 * number of iterations (>= 0), -1 if the bracket does not hold a sign change
 * (the closer end is returned in *p_root then), or -2 if the iterations ran out
 * before the step or the bracket fell below the tolerance (the last iterate is in
 * *p_root). The bisection every other step makes -2 a safeguard, not an outcome. */
int small_volume_solve(FlowBalance balance, void *context, double p_low, double p_high,
                       double p_guess, double *p_root);

/* Lumped pressure rate, seed 001 eq. 11 with dV/dt = 0. */
double small_volume_pressure_rate(double bulk_modulus, double volume, double net_inflow);

/* Pressure of a node joined by n orifices (openings a[k], far pressures p[k])
 * with no storage: the root of sum_k a_k f(p_k - p) = 0 (orifice.h law). A
 * reference case of small_volume_solve with closed forms to test against. */
double orifice_node_pressure(int n, const double *a, const double *p, double dp_lam,
                             double p_guess, int *iterations);

#endif
