#include <math.h>
#include "orifice.h"
#include "small_volume.h"

#define SOLVE_MAX_ITERATIONS 100
#define SOLVE_RELATIVE_TOLERANCE 1e-12

int small_volume_solve(FlowBalance balance, void *context, double p_low, double p_high,
                       double p_guess, double *p_root) {
    double d;
    const double f_low = balance(context, p_low, &d);
    if (!(f_low > 0.0)) { *p_root = p_low; return f_low == 0.0 ? 0 : -1; }
    const double f_high = balance(context, p_high, &d);
    if (!(f_high < 0.0)) { *p_root = p_high; return f_high == 0.0 ? 0 : -1; }

    double p = (p_guess > p_low && p_guess < p_high) ? p_guess : 0.5 * (p_low + p_high);
    const double tolerance = SOLVE_RELATIVE_TOLERANCE * fabs(p_high) + 1e-9;
    for (int it = 1; it <= SOLVE_MAX_ITERATIONS; it++) {
        const double f = balance(context, p, &d);
        if (f == 0.0) { *p_root = p; return it; }
        if (f > 0.0) p_low = p; else p_high = p;  /* decreasing: root lies above where f > 0 */
        double next = p - f / d;
        if (!(d < 0.0) || !(next > p_low && next < p_high)) next = 0.5 * (p_low + p_high);
        const double step = fabs(next - p);
        p = next;
        if (step <= tolerance || p_high - p_low <= tolerance) { *p_root = p; return it; }
    }
    *p_root = p;
    return SOLVE_MAX_ITERATIONS;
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
