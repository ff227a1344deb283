#include <math.h>
#include "orifice.h"
#include "small_volume.h"

#define SOLVE_MAX_ITERATIONS 100
#define SOLVE_RELATIVE_TOLERANCE 1e-12

/* The ends of the bracket are not evaluated up front (for the circuit's nodes the
 * physics guarantees the sign change, and warm-started Newton needs ~3 balance
 * evaluations): a root that converges onto an end is checked there afterwards. */
int small_volume_solve(FlowBalance balance, void *context, double p_low, double p_high,
                       double p_guess, double *p_root) {
    const double low0 = p_low, high0 = p_high;
    const double tolerance = SOLVE_RELATIVE_TOLERANCE * fabs(p_high) + 1e-9;
    /* The bracket is closed: a root on its end (a node whose only open path is a source
     * it has reached: every valve around a supply gallery shut) is found at once from a
     * warm start there, and Newton may land on it, instead of bisecting towards it. */
    double p = (p_guess >= p_low && p_guess <= p_high) ? p_guess : 0.5 * (p_low + p_high);
    double d;
    /* the last two steps: Newton that does not halve the step before the last (a
     * 2-cycle across a kink of the balance, e.g. a valve opening) bisects instead */
    double step = high0 - low0, step_before = step;
    int it = 1;
    for (; it <= SOLVE_MAX_ITERATIONS; it++) {
        const double f = balance(context, p, &d);
        if (f == 0.0) break;
        if (f > 0.0) p_low = p; else p_high = p;  /* decreasing: root lies above where f > 0 */
        const double newton_step = (d < 0.0) ? -f / d : HUGE_VAL;
        /* converged: tested before the bracket, since a step below the rounding of p
         * would land on the bracket end just set and be mistaken for a bad step */
        if (fabs(newton_step) <= tolerance) { p += newton_step; break; }
        double next = p + newton_step;
        if (!(next >= p_low && next <= p_high) || next == p || fabs(newton_step) > 0.5 * fabs(step_before))
            next = 0.5 * (p_low + p_high); /* bisect */
        step_before = step;
        step = next - p;
        p = next;
        if (p_high - p_low <= tolerance) break;
    }
    if (p < low0) p = low0;
    if (p > high0) p = high0;
    *p_root = p;
    /* a root pinned on an end of the bracket: is there really a sign change? */
    if (p - low0 <= tolerance && balance(context, low0, &d) < 0.0) return -1;
    if (high0 - p <= tolerance && balance(context, high0, &d) > 0.0) return -1;
    return it > SOLVE_MAX_ITERATIONS ? -2 : it; /* out of iterations: not a root, say so */
}

double small_volume_pressure_rate(double bulk_modulus, double volume, double net_inflow) {
    return bulk_modulus / volume * net_inflow;
}

typedef struct { int n; const double *a, *p; double dp_lam; } OrificeNode;

static double orifice_node_balance(void *context, double p_node, double *dsum_dp) {
    const OrificeNode *node = (const OrificeNode *)context;
    double sum = 0.0, slope = 0.0, d;
    for (int k = 0; k < node->n; k++) {
        sum += orifice_flow(node->a[k], node->p[k] - p_node, node->dp_lam, &d);
        slope -= d;
    }
    *dsum_dp = slope;
    return sum;
}

double orifice_node_pressure(int n, const double *a, const double *p, double dp_lam,
                             double p_guess, int *iterations) {
    OrificeNode node = { n, a, p, dp_lam };
    double lo = HUGE_VAL, hi = -HUGE_VAL, root;
    for (int k = 0; k < n; k++) {
        if (p[k] < lo) lo = p[k];
        if (p[k] > hi) hi = p[k];
    }
    int it = small_volume_solve(orifice_node_balance, &node, lo, hi, p_guess, &root);
    if (iterations) *iterations = it;
    return root;
}
