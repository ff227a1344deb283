/* The circuit runtime (circuit.h): node assembly, algebraic groups, rates. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "circuit.h"
#include "small_volume.h"

#define SOLVE_MAX_ITERATIONS 100
#define SOLVE_RELATIVE_TOLERANCE 1e-12 /* as small_volume_solve */
#define GAUSS_SEIDEL_MAX_SWEEPS 200

static double floored(double p, double floor_p) {
    return (p > floor_p) ? p : floor_p; /* NaN also maps to the floor */
}

static int node_is_algebraic(const ModelData *m, int n) {
    return lround(m->par[circuit_nodes[n].method]) == NODE_SINGULAR_PERTURBATION;
}

/* Evaluate component c at node pressures pn (floored), states x, inputs u;
 * its rates and outputs go to dx, y (arrays laid out as ModelData's). */
static void evaluate_component(const ModelData *m, int c, const double *pn, const double *x,
                               const double *u, double *dx, double *y, ComponentIO *io) {
    const CircuitComponent *cc = &circuit_components[c];
    double p[CIRCUIT_MAX_PORTS];
    for (int k = 0; k < cc->type->n_ports; k++) {
        const int n = cc->port_node[k];
        p[k] = n == CIRCUIT_TANK ? m->g.tank_pressure : pn[n];
    }
    memset(io->q, 0, sizeof io->q);
    memset(io->dq_dp, 0, sizeof io->dq_dp);
    memset(io->volume, 0, sizeof io->volume);
    memset(io->compliance, 0, sizeof io->compliance);
    io->p = p;
    io->par = m->par + cc->par;
    io->x = x + cc->x;
    io->u = u + cc->u;
    io->g = &m->g;
    io->dx = dx + cc->x;
    io->y = y + cc->y;
    cc->type->evaluate(io);
    io->p = NULL; /* p lives on this stack frame */
}

/* ---- algebraic groups ------------------------------------------------------ */

/* The nodes of one group of neighbouring algebraic nodes and the components that
 * touch them (in circuit order, each once). */
typedef struct {
    int n_nodes, nodes[CIRCUIT_N_NODES_STORAGE];
    int n_comps, comps[CIRCUIT_N_COMPONENTS_STORAGE];
    int slot[CIRCUIT_N_NODES_STORAGE]; /* node -> position in nodes[], or -1 */
    double p_low, p_high;
    int flow_source; /* a pump feeds it: its highest pressure is not known from around it */
} Group;

static void build_group(int seed, const int *algebraic, int *assigned, Group *g) {
    int used[CIRCUIT_N_COMPONENTS_STORAGE] = {0};
    g->n_nodes = 0;
    g->n_comps = 0;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) g->slot[n] = -1;
    g->nodes[g->n_nodes++] = seed;
    g->slot[seed] = 0;
    assigned[seed] = 1;
    for (int head = 0; head < g->n_nodes; head++) {
        const CircuitNode *node = &circuit_nodes[g->nodes[head]];
        for (int a = 0; a < node->n_adjacent; a++) {
            const int c = circuit_adjacency[node->first_adjacent + a];
            const CircuitComponent *cc = &circuit_components[c];
            used[c] = 1;
            for (int k = 0; k < cc->type->n_ports; k++) {
                const int j = cc->port_node[k];
                if (j >= 0 && algebraic[j] && !assigned[j]) {
                    assigned[j] = 1;
                    g->slot[j] = g->n_nodes;
                    g->nodes[g->n_nodes++] = j;
                }
            }
        }
    }
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++)
        if (used[c]) g->comps[g->n_comps++] = c;
}

/* Bracket of every node of the group: at the floor every flow points into it, at
 * the highest pressure around it (neighbouring nodes, tank, sources) every flow
 * points out, for the monotone components of the library. */
static void group_bracket(const ModelData *m, const double *pn, Group *g) {
    double high = 0.0;
    for (int i = 0; i < g->n_comps; i++) {
        const CircuitComponent *cc = &circuit_components[g->comps[i]];
        if (cc->type->source_pressure) {
            const double s = cc->type->source_pressure(m->par + cc->par);
            if (s > high) high = s;
        }
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int j = cc->port_node[k];
            if (j >= 0 && g->slot[j] >= 0) continue;
            const double p = j == CIRCUIT_TANK ? m->g.tank_pressure : pn[j];
            if (p > high) high = p;
        }
    }
    g->p_low = m->g.oil.cavitation_pressure;
    g->p_high = high > g->p_low ? high : g->p_low;
    g->flow_source = 0;
    for (int i = 0; i < g->n_comps; i++) g->flow_source |= circuit_components[g->comps[i]].type->flow_source;
}

#define BRACKET_LIMIT 1e10 /* Pa: no hydraulic circuit holds 100 000 bar */

typedef struct {
    const ModelData *m;
    Group *g;
    double *pn;
    const double *x, *u;
    double *dx, *y;
    int node; /* for the scalar balance */
} Balance;

/* Net inflow of every group node (R) and its Jacobian (J, row-major n x n). */
static void group_residual(Balance *b, double *R, double *J) {
    const Group *g = b->g;
    ComponentIO io;
    for (int i = 0; i < g->n_nodes; i++) R[i] = 0.0;
    if (J) for (int i = 0; i < g->n_nodes * g->n_nodes; i++) J[i] = 0.0;
    for (int i = 0; i < g->n_comps; i++) {
        const int c = g->comps[i];
        const CircuitComponent *cc = &circuit_components[c];
        evaluate_component(b->m, c, b->pn, b->x, b->u, b->dx, b->y, &io);
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int row = cc->port_node[k] >= 0 ? g->slot[cc->port_node[k]] : -1;
            if (row < 0) continue;
            R[row] += io.q[k];
            if (!J) continue;
            for (int l = 0; l < cc->type->n_ports; l++) {
                const int col = cc->port_node[l] >= 0 ? g->slot[cc->port_node[l]] : -1;
                if (col >= 0) J[row * g->n_nodes + col] += io.dq_dp[k][l];
            }
        }
    }
}

/* The scalar balance of one group node with the others held (small_volume_solve). */
static double scalar_balance(void *context, double p, double *dsum_dp) {
    Balance *b = (Balance *)context;
    double R[CIRCUIT_N_NODES_STORAGE], J[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE];
    const int i = b->g->slot[b->node];
    b->pn[b->node] = p;
    group_residual(b, R, J);
    *dsum_dp = J[i * b->g->n_nodes + i];
    return R[i];
}

/* A group fed by a flow source: raise the top of the bracket until every node
 * drains there (all at p_high), so the root lies inside. */
static void grow_bracket(Balance *b) {
    Group *g = b->g;
    double keep[CIRCUIT_N_NODES_STORAGE], R[CIRCUIT_N_NODES_STORAGE];
    for (int i = 0; i < g->n_nodes; i++) keep[i] = b->pn[g->nodes[i]];
    for (;;) {
        for (int i = 0; i < g->n_nodes; i++) b->pn[g->nodes[i]] = g->p_high;
        group_residual(b, R, NULL);
        double most = -HUGE_VAL;
        for (int i = 0; i < g->n_nodes; i++) if (R[i] > most) most = R[i];
        if (most <= 0.0 || g->p_high >= BRACKET_LIMIT) break;
        g->p_high = g->p_low + 2.0 * (g->p_high - g->p_low);
    }
    for (int i = 0; i < g->n_nodes; i++) b->pn[g->nodes[i]] = keep[i];
}

/* Solve J d = r in place (Gaussian elimination, partial pivoting); 0 if singular. */
static int solve_linear(int n, double *J, double *r) {
    for (int col = 0; col < n; col++) {
        int piv = col;
        for (int row = col + 1; row < n; row++)
            if (fabs(J[row * n + col]) > fabs(J[piv * n + col])) piv = row;
        if (!(fabs(J[piv * n + col]) > 0.0)) return 0;
        if (piv != col) {
            for (int k = 0; k < n; k++) {
                const double t = J[col * n + k]; J[col * n + k] = J[piv * n + k]; J[piv * n + k] = t;
            }
            const double t = r[col]; r[col] = r[piv]; r[piv] = t;
        }
        for (int row = col + 1; row < n; row++) {
            const double f = J[row * n + col] / J[col * n + col];
            for (int k = col; k < n; k++) J[row * n + k] -= f * J[col * n + k];
            r[row] -= f * r[col];
        }
    }
    for (int row = n - 1; row >= 0; row--) {
        double s = r[row];
        for (int k = row + 1; k < n; k++) s -= J[row * n + k] * r[k];
        r[row] = s / J[row * n + row];
    }
    return 1;
}

static double max_abs(int n, const double *v) {
    double s = 0.0;
    for (int i = 0; i < n; i++) if (fabs(v[i]) > s) s = fabs(v[i]);
    return s;
}

/* Roots of the group's balances into pn[group nodes]; returns the iterations, or
 * -1 if no root lies in the bracket. Warm start: the values pn holds. */
static int solve_group(Balance *b) {
    Group *g = b->g;
    const int n = g->n_nodes;
    if (g->flow_source) grow_bracket(b);
    const double tolerance = SOLVE_RELATIVE_TOLERANCE * fabs(g->p_high) + 1e-9;
    if (n == 1) { /* the seed-000 scalar case: bracketed Newton with bisection */
        double root;
        b->node = g->nodes[0];
        const int it = small_volume_solve(scalar_balance, b, g->p_low, g->p_high, b->pn[b->node], &root);
        b->pn[b->node] = root;
        return it;
    }
    double R[CIRCUIT_N_NODES_STORAGE], J[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE];
    double d[CIRCUIT_N_NODES_STORAGE], p0[CIRCUIT_N_NODES_STORAGE], Rt[CIRCUIT_N_NODES_STORAGE];
    for (int i = 0; i < n; i++) {
        double *p = &b->pn[g->nodes[i]];
        if (!(*p > g->p_low && *p < g->p_high)) *p = 0.5 * (g->p_low + g->p_high);
    }
    /* Newton with backtracking on the largest residual, kept inside the bracket */
    group_residual(b, R, J);
    for (int it = 1; it <= SOLVE_MAX_ITERATIONS / 2; it++) {
        for (int i = 0; i < n; i++) d[i] = -R[i];
        if (!solve_linear(n, J, d)) break;
        const double r0 = max_abs(n, R);
        for (int i = 0; i < n; i++) p0[i] = b->pn[g->nodes[i]];
        double scale = 1.0;
        for (int halving = 0; halving < 20; halving++, scale *= 0.5) {
            for (int i = 0; i < n; i++) {
                double p = p0[i] + scale * d[i];
                b->pn[g->nodes[i]] = p < g->p_low ? g->p_low : (p > g->p_high ? g->p_high : p);
            }
            group_residual(b, Rt, NULL);
            if (max_abs(n, Rt) < r0) break;
        }
        double moved = 0.0;
        for (int i = 0; i < n; i++) {
            const double s = fabs(b->pn[g->nodes[i]] - p0[i]);
            if (s > moved) moved = s;
        }
        group_residual(b, R, J);
        if (moved <= tolerance) return it;
    }
    /* Fallback: nonlinear Gauss-Seidel of bracketed scalar solves. */
    for (int sweep = 1; sweep <= GAUSS_SEIDEL_MAX_SWEEPS; sweep++) {
        double moved = 0.0;
        for (int i = 0; i < n; i++) {
            double root;
            b->node = g->nodes[i];
            const double before = b->pn[b->node];
            const int it = small_volume_solve(scalar_balance, b, g->p_low, g->p_high, before, &root);
            b->pn[b->node] = root;
            if (it < 0) return -1;
            if (fabs(root - before) > moved) moved = fabs(root - before);
        }
        if (moved <= tolerance) return SOLVE_MAX_ITERATIONS / 2 + sweep;
    }
    return -1;
}

/* Solve every group of the nodes marked algebraic; roots into pn, iterations per node. */
static int solve_algebraic_nodes(const ModelData *m, const int *algebraic, double *pn, const double *x,
                                 const double *u, double *dx, double *y, double *iterations) {
    int assigned[CIRCUIT_N_NODES_STORAGE] = {0};
    int status = 0;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        if (!algebraic[n] || assigned[n]) continue;
        Group g;
        build_group(n, algebraic, assigned, &g);
        group_bracket(m, pn, &g);
        Balance b = { m, &g, pn, x, u, dx, y, n };
        const int it = solve_group(&b);
        if (it < 0) status = -1;
        for (int i = 0; i < g.n_nodes; i++) iterations[g.nodes[i]] = it;
    }
    return status;
}

/* ---- the rates ------------------------------------------------------------- */

/* Sum the components into the nodes and write every rate and output. */
static void assemble(const ModelData *m, const double *pn, const double *x, const double *u,
                     double *dx, double *y, const double *iterations) {
    const OilParams *oil = &m->g.oil;
    const double fl = oil->cavitation_pressure;
    double Q[CIRCUIT_N_NODES_STORAGE], V[CIRCUIT_N_NODES_STORAGE], C[CIRCUIT_N_NODES_STORAGE];
    ComponentIO io;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        Q[n] = 0.0;
        V[n] = m->par[circuit_nodes[n].V];
        C[n] = 0.0;
    }
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        evaluate_component(m, c, pn, x, u, dx, y, &io);
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int n = cc->port_node[k];
            if (n < 0) continue;
            Q[n] += io.q[k];
            V[n] += io.volume[k];
            C[n] += io.compliance[k];
        }
    }
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        const CircuitNode *node = &circuit_nodes[n];
        const double line = m->par[node->V];
        const double beta = oil_bulk_modulus_with_hose(oil, oil_bulk_modulus(oil, pn[n]),
                                                       node->hose ? line / V[n] : 0.0);
        double *out = y + node->y;
        out[NODE_OUT_VOLUME] = V[n];
        out[NODE_OUT_BETA] = beta;
        out[NODE_OUT_ITERATIONS] = iterations[n];
        if (node_is_algebraic(m, n)) {
            dx[n] = 0.0;
            continue;
        }
        /* seed 001 eq. 11 with component compliances: (V/beta + C) dp/dt = sum Q */
        double rate = C[n] == 0.0 ? beta / V[n] * Q[n] : Q[n] / (V[n] / beta + C[n]);
        if (x[n] <= fl && rate < 0.0) rate = 0.0; /* cavitating: the pressure stays on the floor */
        dx[n] = rate;
    }
}

/* dp_root/dt of the algebraic nodes (circuit.h): -J^-1 dR/dt with dR/dt the directional
 * difference of the residual along the rates of every other state. */
static void algebraic_rates(const ModelData *m, const int *algebraic, const double *pn, const double *x,
                            const double *u, double *dx) {
    double xp[CIRCUIT_N_X_STORAGE], pp[CIRCUIT_N_NODES_STORAGE];
    double dxs[CIRCUIT_N_X_STORAGE], ys[CIRCUIT_N_Y_STORAGE];
    double R0[CIRCUIT_N_NODES_STORAGE], R1[CIRCUIT_N_NODES_STORAGE];
    double J[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE];
    const double fl = m->g.oil.cavitation_pressure;
    /* eps: a time small against every state's own scale of change (pressures on 1 bar) */
    double fastest = 0.0;
    for (int i = 0; i < CIRCUIT_N_X; i++) {
        if (i < CIRCUIT_N_NODES && algebraic[i]) continue;
        const double scale = fmax(fabs(x[i]), i < CIRCUIT_N_NODES ? 1e5 : 1.0);
        const double r = fabs(dx[i]) / scale;
        if (r > fastest) fastest = r;
    }
    int assigned[CIRCUIT_N_NODES_STORAGE] = {0};
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        if (!algebraic[n] || assigned[n]) continue;
        Group g;
        build_group(n, algebraic, assigned, &g);
        if (!(fastest > 0.0)) {
            for (int i = 0; i < g.n_nodes; i++) dx[g.nodes[i]] = 0.0;
            continue;
        }
        const double eps = 1e-7 / fastest;
        for (int i = 0; i < CIRCUIT_N_X; i++) xp[i] = x[i] + eps * dx[i];
        for (int j = 0; j < CIRCUIT_N_NODES; j++) pp[j] = algebraic[j] ? pn[j] : floored(xp[j], fl);
        double pc[CIRCUIT_N_NODES_STORAGE];
        memcpy(pc, pn, sizeof pc);
        Balance b0 = { m, &g, pc, x, u, dxs, ys, n };
        Balance b1 = { m, &g, pp, xp, u, dxs, ys, n };
        group_residual(&b0, R0, J);
        group_residual(&b1, R1, NULL);
        double r[CIRCUIT_N_NODES_STORAGE];
        for (int i = 0; i < g.n_nodes; i++) r[i] = -(R1[i] - R0[i]) / eps;
        const int ok = solve_linear(g.n_nodes, J, r);
        for (int i = 0; i < g.n_nodes; i++) dx[g.nodes[i]] = ok && isfinite(r[i]) ? r[i] : 0.0;
    }
}

int circuit_evaluate(const ModelData *m, const double *u, double *x, double *dx, double *y, int mode) {
    const double fl = m->g.oil.cavitation_pressure;
    double pn[CIRCUIT_N_NODES_STORAGE], iterations[CIRCUIT_N_NODES_STORAGE];
    int algebraic[CIRCUIT_N_NODES_STORAGE];
    int any = 0;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        pn[n] = floored(x[n], fl);
        algebraic[n] = node_is_algebraic(m, n);
        iterations[n] = 0.0;
        any |= algebraic[n];
    }
    int status = 0;
    if (any) {
        status = solve_algebraic_nodes(m, algebraic, pn, x, u, dx, y, iterations);
        if (mode == CIRCUIT_STAGE)
            for (int n = 0; n < CIRCUIT_N_NODES; n++) if (algebraic[n]) x[n] = pn[n];
    }
    assemble(m, pn, x, u, dx, y, iterations);
    if (any && mode == CIRCUIT_EXCHANGE) algebraic_rates(m, algebraic, pn, x, u, dx);
    return status;
}

int circuit_initial_balance(ModelData *m, const int *balance) {
    double pn[CIRCUIT_N_NODES_STORAGE], iterations[CIRCUIT_N_NODES_STORAGE];
    for (int n = 0; n < CIRCUIT_N_NODES; n++) pn[n] = floored(m->x[n], m->g.oil.cavitation_pressure);
    const int status = solve_algebraic_nodes(m, balance, pn, m->x, m->in, m->dx, m->y, iterations);
    for (int n = 0; n < CIRCUIT_N_NODES; n++) if (balance[n]) m->x[n] = pn[n];
    return status;
}

/* ---- stiffness bound ----------------------------------------------------------- */

double circuit_stiffest_eigenvalue(const ModelData *m, char *what, size_t what_len) {
    const double beta = m->g.oil.bulk_modulus; /* upper bound of beta_e for every oil model */
    double slope[CIRCUIT_N_NODES_STORAGE], vmin[CIRCUIT_N_NODES_STORAGE];
    double lambda = 0.0;
    ComponentIO io;
    ComponentBounds bounds;
    if (what && what_len) what[0] = '\0';
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        slope[n] = 0.0;
        vmin[n] = m->par[circuit_nodes[n].V];
    }
    memset(&io, 0, sizeof io);
    io.g = &m->g;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        memset(&bounds, 0, sizeof bounds);
        io.par = m->par + cc->par;
        io.u = m->in + cc->u;
        cc->type->bounds(&io, &bounds);
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int n = cc->port_node[k];
            if (n < 0) continue;
            slope[n] += bounds.port_slope[k];
            vmin[n] += bounds.volume_min[k];
        }
        for (int i = 0; i < cc->type->n_states; i++) {
            if (bounds.state_rate[i] > lambda) {
                lambda = bounds.state_rate[i];
                if (what) snprintf(what, what_len, "the state %s, rate bound %s", cc->state_names[i],
                                   cc->state_bound_text[i]);
            }
        }
    }
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        if (node_is_algebraic(m, n)) continue;
        const double l = beta / vmin[n] * slope[n];
        if (l > lambda) {
            lambda = l;
            if (what) snprintf(what, what_len, "the lumped node %s, oil.bulkModulus / its smallest volume "
                               "x the steepest flow slopes into it (it grows with the valve and orifice "
                               "coefficients and shrinks with orifice.laminarPressureDrop and the node's "
                               "volumes; or set %s = 1, singular perturbation, for a small volume)",
                               circuit_nodes[n].pressure_name, circuit_nodes[n].method_name);
        }
    }
    return lambda;
}
