/* The circuit runtime (circuit.h): node assembly, algebraic groups, rates. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "circuit.h"
#include "small_volume.h"

#define SOLVE_MAX_ITERATIONS 100
#define SOLVE_RELATIVE_TOLERANCE 1e-12 /* as small_volume_solve */
#define GAUSS_SEIDEL_MAX_SWEEPS 200
#define BRACKET_LIMIT 1e10 /* Pa: no hydraulic circuit holds 100 000 bar */

static double floored(double p, double floor_p) {
    return (p > floor_p) ? p : floor_p; /* NaN also maps to the floor */
}

static int method_is_algebraic(const ModelData *m, int n) {
    return m->par[circuit_nodes[n].method] > 0.5; /* NODE_SINGULAR_PERTURBATION, a checked whole number */
}

/* Evaluate component c at node pressures pn (floored), states x, inputs u;
 * its rates and outputs go to dx, y (arrays laid out as ModelData's). */
static void evaluate_component(const ModelData *m, int c, const double *pn, const double *x,
                               const double *u, double *dx, double *y, ComponentIO *io, int jacobian) {
    const CircuitComponent *cc = &circuit_components[c];
    const int n_ports = cc->type->n_ports;
    double p[CIRCUIT_MAX_PORTS];
    for (int k = 0; k < n_ports; k++) {
        const int n = cc->port_node[k];
        p[k] = n == CIRCUIT_TANK ? m->g.tank_pressure : pn[n];
        io->volume[k] = 0.0;   /* q and dq_dp: every component writes its whole block */
        io->compliance[k] = 0.0;
        io->leak[k] = 0.0;
        io->stored[k] = 0.0;
    }
    io->books = 0; /* a component that books writes all four of its energy fields */
    io->p = p;
    io->par = m->par + cc->par;
    io->x = x + cc->x;
    io->u = u + cc->u;
    io->g = &m->g;
    io->dx = dx + cc->x;
    io->y = y + cc->y;
    io->jacobian = jacobian;
    cc->type->evaluate(io);
    io->p = NULL; /* p lives on this stack frame */
}

/* ---- the plan: algebraic nodes and their groups ------------------------------ */

void circuit_plan(const ModelData *m, const int *algebraic, CircuitPlan *plan) {
    int used[CIRCUIT_N_COMPONENTS_STORAGE];
    plan->any = 0;
    plan->n_groups = 0;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        plan->algebraic[n] = algebraic ? (algebraic[n] != 0) : method_is_algebraic(m, n);
        plan->group_of[n] = -1;
        plan->slot[n] = -1;
        plan->any |= plan->algebraic[n];
    }
    int n_nodes = 0, n_comps = 0;
    plan->node_start[0] = plan->comp_start[0] = 0;
    for (int seed = 0; seed < CIRCUIT_N_NODES; seed++) {
        if (!plan->algebraic[seed] || plan->group_of[seed] >= 0) continue;
        const int g = plan->n_groups++;
        const int first = n_nodes;
        for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) used[c] = 0;
        plan->nodes[n_nodes++] = seed;
        plan->group_of[seed] = g;
        plan->slot[seed] = 0;
        for (int head = first; head < n_nodes; head++) { /* breadth first over shared components */
            const CircuitNode *node = &circuit_nodes[plan->nodes[head]];
            for (int a = 0; a < node->n_adjacent; a++) {
                const int c = circuit_adjacency[node->first_adjacent + a];
                const CircuitComponent *cc = &circuit_components[c];
                used[c] = 1;
                for (int k = 0; k < cc->type->n_ports; k++) {
                    const int j = cc->port_node[k];
                    if (j >= 0 && plan->algebraic[j] && plan->group_of[j] < 0) {
                        plan->group_of[j] = g;
                        plan->slot[j] = n_nodes - first;
                        plan->nodes[n_nodes++] = j;
                    }
                }
            }
        }
        for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) /* circuit order, each once */
            if (used[c]) plan->comps[n_comps++] = c;
        plan->node_start[g + 1] = n_nodes;
        plan->comp_start[g + 1] = n_comps;
    }
}

/* One group of a plan, with its bracket. */
typedef struct {
    const CircuitPlan *plan;
    int index, n_nodes, n_comps;
    const int *nodes, *comps;
    double p_low, p_high;
    int flow_source; /* a pump feeds it: its highest pressure is not known from around it */
} Group;

static Group group_of_plan(const CircuitPlan *plan, int g) {
    Group G;
    G.plan = plan;
    G.index = g;
    G.nodes = plan->nodes + plan->node_start[g];
    G.n_nodes = plan->node_start[g + 1] - plan->node_start[g];
    G.comps = plan->comps + plan->comp_start[g];
    G.n_comps = plan->comp_start[g + 1] - plan->comp_start[g];
    G.p_low = G.p_high = 0.0;
    G.flow_source = 0;
    return G;
}

/* Position of node j in group g, or -1 (also for the tank). */
static int row_of(const Group *g, int j) {
    return (j >= 0 && g->plan->group_of[j] == g->index) ? g->plan->slot[j] : -1;
}

/* Bracket of every node of the group: at the floor every flow points into it, at
 * the highest pressure around it (neighbouring nodes, tank, sources) every flow
 * points out, for the monotone components of the library. */
static void group_bracket(const ModelData *m, const double *pn, Group *g) {
    double high = 0.0;
    for (int i = 0; i < g->n_comps; i++) {
        const CircuitComponent *cc = &circuit_components[g->comps[i]];
        g->flow_source |= cc->type->flow_source;
        if (cc->type->source_pressure) {
            const double s = cc->type->source_pressure(m->par + cc->par);
            if (s > high) high = s;
        }
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int j = cc->port_node[k];
            if (row_of(g, j) >= 0) continue;
            const double p = j == CIRCUIT_TANK ? m->g.tank_pressure : pn[j];
            if (p > high) high = p;
        }
    }
    g->p_low = m->g.oil.cavitation_pressure;
    g->p_high = high > g->p_low ? high : g->p_low;
}

/* What a component gave the nodes at its last evaluation inside a scalar node solve,
 * so the assembly need not evaluate it again there. In a single-node group only that
 * node's pressure moves during the solve (the component's other ports are lumped nodes
 * or the tank), so the memo holds while that pressure is the one it was made at. */
typedef struct {
    int valid, node;
    double p_node;
    double q[CIRCUIT_MAX_PORTS], volume[CIRCUIT_MAX_PORTS], compliance[CIRCUIT_MAX_PORTS];
    double leak[CIRCUIT_MAX_PORTS], stored[CIRCUIT_MAX_PORTS];
    int books;
    double work, loss, ambient, held_energy, edge_loss[CIRCUIT_MAX_EDGES];
} ComponentMemo;

typedef struct {
    const ModelData *m;
    Group *g;
    double *pn;
    const double *x, *u;
    double *dx, *y;
    int node;            /* for the scalar balance */
    ComponentMemo *memo; /* NULL: remember nothing */
} Balance;

static void remember(ComponentMemo *memo, const ComponentIO *io, const double *pn, int node) {
    memo->valid = 1;
    memo->node = node;
    memo->p_node = pn[node];
    memcpy(memo->q, io->q, sizeof memo->q);
    memcpy(memo->volume, io->volume, sizeof memo->volume);
    memcpy(memo->compliance, io->compliance, sizeof memo->compliance);
    memcpy(memo->leak, io->leak, sizeof memo->leak);
    memcpy(memo->stored, io->stored, sizeof memo->stored);
    memo->books = io->books;
    memo->work = io->work;
    memo->loss = io->loss;
    memo->ambient = io->ambient;
    memo->held_energy = io->held_energy;
    memcpy(memo->edge_loss, io->edge_loss, sizeof memo->edge_loss);
}

static int recalled(const ComponentMemo *memo, const double *pn) {
    return memo->valid && pn[memo->node] == memo->p_node;
}

/* Net inflow of every group node (R) and its Jacobian (J, row-major n x n; may be NULL). */
static void group_residual(Balance *b, double *R, double *J) {
    const Group *g = b->g;
    const int n = g->n_nodes;
    ComponentIO io;
    for (int i = 0; i < n; i++) R[i] = 0.0;
    if (J) for (int i = 0; i < n * n; i++) J[i] = 0.0;
    for (int i = 0; i < g->n_comps; i++) {
        const int c = g->comps[i];
        const CircuitComponent *cc = &circuit_components[c];
        const int n_ports = cc->type->n_ports;
        int rows[CIRCUIT_MAX_PORTS]; /* each port's row in the group, or -1 */
        evaluate_component(b->m, c, b->pn, b->x, b->u, b->dx, b->y, &io, J != NULL);
        if (b->memo) b->memo[c].valid = 0;
        for (int k = 0; k < n_ports; k++) rows[k] = row_of(g, cc->port_node[k]);
        for (int k = 0; k < n_ports; k++) {
            const int row = rows[k];
            if (row < 0) continue;
            R[row] += io.q[k];
            if (!J) continue;
            for (int l = 0; l < n_ports; l++)
                if (rows[l] >= 0) J[row * n + rows[l]] += io.dq_dp[k][l];
        }
    }
}

/* The scalar balance of one group node with the others held (small_volume_solve):
 * only that node's flows and their slope with respect to its own pressure. */
static double scalar_balance(void *context, double p, double *dsum_dp) {
    Balance *b = (Balance *)context;
    const int node = b->node;
    ComponentIO io;
    double sum = 0.0, slope = 0.0;
    b->pn[node] = p;
    const CircuitNode *nd = &circuit_nodes[node];
    for (int a = 0; a < nd->n_adjacent; a++) {
        const int c = circuit_adjacency[nd->first_adjacent + a];
        const CircuitComponent *cc = &circuit_components[c];
        evaluate_component(b->m, c, b->pn, b->x, b->u, b->dx, b->y, &io, 1);
        if (b->memo) remember(&b->memo[c], &io, b->pn, node);
        for (int k = 0; k < cc->type->n_ports; k++) {
            if (cc->port_node[k] != node) continue;
            sum += io.q[k];
            for (int l = 0; l < cc->type->n_ports; l++)
                if (cc->port_node[l] == node) slope += io.dq_dp[k][l];
        }
    }
    *dsum_dp = slope;
    return sum;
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
        /* the last balance was evaluated within the tolerance of the root: take that
         * point, so the components evaluated there need not be evaluated again */
        if (!(fabs(root - b->pn[b->node]) <= tolerance)) b->pn[b->node] = root;
        return it;
    }
    double R[CIRCUIT_N_NODES_STORAGE], J[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE];
    double d[CIRCUIT_N_NODES_STORAGE], p0[CIRCUIT_N_NODES_STORAGE], Rt[CIRCUIT_N_NODES_STORAGE];
    double Jt[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE];
    for (int i = 0; i < n; i++) {
        double *p = &b->pn[g->nodes[i]];
        if (!(*p > g->p_low && *p < g->p_high)) *p = 0.5 * (g->p_low + g->p_high);
    }
    /* Newton with backtracking on the largest residual, kept inside the bracket. Each trial
     * point's residual comes with its Jacobian, so the accepted one is the next iteration's. */
    group_residual(b, R, J);
    double full_step_before = -1.0; /* the last Newton step's size if it was taken whole, else -1 */
    for (int it = 1; it <= SOLVE_MAX_ITERATIONS / 2; it++) {
        for (int i = 0; i < n; i++) d[i] = -R[i];
        if (!solve_linear(n, J, d)) break;
        const double r0 = max_abs(n, R);
        for (int i = 0; i < n; i++) p0[i] = b->pn[g->nodes[i]];
        /* converged: a step within the tolerance is taken whole (as small_volume_solve); the
         * residuals there are rounding, and a line search on them would halve in vain. After a
         * whole step the contraction theta = |d_k| / |d_k-1| bounds the error left after this
         * step by theta / (1 - theta) |d_k| (Hairer & Wanner II, IV.8 eq. 8.10): within the
         * tolerance, the step is the last and the residual after it is not evaluated. */
        const double step = max_abs(n, d);
        const double theta = full_step_before > 0.0 ? step / full_step_before : 1.0;
        const int converged = step <= tolerance || (theta < 0.5 && theta / (1.0 - theta) * step <= tolerance);
        double scale = 1.0;
        int clamped = 0;
        for (int halving = 0; halving < 20; halving++, scale *= 0.5) {
            clamped = 0;
            for (int i = 0; i < n; i++) {
                const double p = p0[i] + scale * d[i];
                clamped |= p < g->p_low || p > g->p_high;
                b->pn[g->nodes[i]] = p < g->p_low ? g->p_low : (p > g->p_high ? g->p_high : p);
            }
            if (converged) return it;
            group_residual(b, Rt, Jt);
            if (max_abs(n, Rt) < r0) break;
        }
        full_step_before = (scale == 1.0 && !clamped) ? step : -1.0;
        double moved = 0.0;
        for (int i = 0; i < n; i++) {
            const double s = fabs(b->pn[g->nodes[i]] - p0[i]);
            if (s > moved) moved = s;
        }
        if (moved <= tolerance) return it;
        memcpy(R, Rt, sizeof R); /* the residual and Jacobian at the point reached */
        memcpy(J, Jt, sizeof J);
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

/* Solve every group of the plan; roots into pn, iterations per node. */
static int solve_algebraic_nodes(const ModelData *m, const CircuitPlan *plan, double *pn, const double *x,
                                 const double *u, double *dx, double *y, double *iterations, ComponentMemo *memo) {
    int status = 0;
    for (int gi = 0; gi < plan->n_groups; gi++) {
        Group g = group_of_plan(plan, gi);
        group_bracket(m, pn, &g);
        Balance b = { m, &g, pn, x, u, dx, y, g.nodes[0], memo };
        const int it = solve_group(&b);
        if (it < 0) status = -1;
        for (int i = 0; i < g.n_nodes; i++) iterations[g.nodes[i]] = it;
    }
    return status;
}

/* ---- the rates ------------------------------------------------------------- */

/* Sum the components into the nodes and write every rate and output. */
static void assemble(const ModelData *m, const CircuitPlan *plan, const double *pn, const double *x,
                     const double *u, double *dx, double *y, const double *iterations, int outputs,
                     const ComponentMemo *memo) {
    const OilParams *oil = &m->g.oil;
    const double fl = oil->cavitation_pressure;
    double Q[CIRCUIT_N_NODES_STORAGE], V[CIRCUIT_N_NODES_STORAGE], C[CIRCUIT_N_NODES_STORAGE];
    double *bal = y + CIRCUIT_Y_BALANCE, held = 0.0;
    double *en = y + CIRCUIT_Y_ENERGY, *en_comp = en + E_N_RATES, *en_edge = en_comp + 2 * CIRCUIT_N_COMPONENTS;
    double held_energy = 0.0;
    const double pt = m->g.tank_pressure, inverse_liquid = 1.0 / oil->bulk_modulus;
    ComponentIO io;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        Q[n] = 0.0;
        V[n] = m->par[circuit_nodes[n].V];
        C[n] = 0.0;
    }
    for (int i = BAL_RATE_IN; i <= BAL_RATE_COMPRESSION; i++) bal[i] = 0.0;
    for (int i = 0; i < E_N_RATES; i++) en[i] = 0.0;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        const double *q = io.q, *vol = io.volume, *compl = io.compliance, *leak = io.leak, *stored = io.stored;
        const ComponentMemo *books = NULL;
        if (memo && recalled(&memo[c], pn)) {
            books = &memo[c];
            q = memo[c].q;
            vol = memo[c].volume;
            compl = memo[c].compliance;
            leak = memo[c].leak;
            stored = memo[c].stored;
        } else {
            evaluate_component(m, c, pn, x, u, dx, y, &io, 0);
        }
        double net = 0.0, net_leak = 0.0, adds = 0.0, power = 0.0, leakage = 0.0;
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int n = cc->port_node[k];
            if (n < 0) continue; /* a tank port carries no energy above p_t */
            power += (pn[n] - pt) * q[k];
            leakage -= (pn[n] - pt) * leak[k];
            Q[n] += q[k];
            V[n] += vol[k];
            C[n] += compl[k];
            net += q[k];
            net_leak += leak[k];
            adds += vol[k];
            held += stored[k];
        }
        /* what the component gives the nodes in all: a source's delivery, a cylinder's chamber
         * motion (its volume is held), else what it returns to the tank (a storage type's volume
         * is constant: a line segment on the tank passes the tank's oil) */
        bal[BAL_RATE_LEAK] -= net_leak;
        if (cc->type->flow_source || cc->type->source_pressure) bal[BAL_RATE_IN] += net - net_leak;
        else if (!(adds > 0.0) || cc->type->storage) bal[BAL_RATE_OUT] -= net - net_leak;
        /* the energy books (circuit.h, E_*): what its laws say its power becomes */
        const int booked = books ? books->books : io.books;
        const int source = cc->type->flow_source || cc->type->source_pressure != NULL;
        double dissipated = -power, work = 0.0;
        en[E_LEAKAGE] += leakage;
        if (booked) {
            const double loss = books ? books->loss : io.loss;
            work = books ? books->work : io.work;
            dissipated = leakage + loss;
            en[E_LOSS] += loss;
            en[E_AMBIENT] += books ? books->ambient : io.ambient;
            held_energy += books ? books->held_energy : io.held_energy;
            if (source) en[E_INPUT] -= work;
            else en[E_WORK] += work;
        } else if (source) { /* its input is what it delivers: as a pump's, minus the work it gives */
            work = -(power + leakage);
            en[E_INPUT] += power + leakage;
            dissipated = leakage;
        } else {
            en[E_THROTTLING] -= power + leakage;
        }
        en_comp[2 * c] = dissipated;
        en_comp[2 * c + 1] = work;
        const double *edge_loss = books ? books->edge_loss : io.edge_loss;
        for (int e = 0; e < cc->type->n_edges; e++) *en_edge++ = edge_loss[e];
    }
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        const CircuitNode *node = &circuit_nodes[n];
        double *out = y + node->y;
        out[NODE_OUT_VOLUME] = V[n];
        out[NODE_OUT_ITERATIONS] = iterations[n];
        held += V[n];
        if (plan->algebraic[n]) {
            dx[n] = 0.0;
            en[E_ROOT] += (pn[n] - pt) * Q[n]; /* what the root's tolerance leaves */
            if (outputs) /* its modulus is only read by an importer */
                out[NODE_OUT_BETA] = oil_bulk_modulus_with_hose(oil, oil_bulk_modulus(oil, pn[n]),
                                                                node->hose ? m->par[node->V] / V[n] : 0.0);
            continue;
        }
        const double beta_e = oil_bulk_modulus(oil, pn[n]);
        const double beta = oil_bulk_modulus_with_hose(oil, beta_e, node->hose ? m->par[node->V] / V[n] : 0.0);
        out[NODE_OUT_BETA] = beta;
        /* seed 001 eq. 11 with component compliances: (V/beta + C) dp/dt = sum Q */
        double rate = C[n] == 0.0 ? beta / V[n] * Q[n] : Q[n] / (V[n] / beta + C[n]);
        const double gauge = pn[n] - pt;
        if (x[n] <= fl && rate < 0.0) { /* cavitating: the pressure stays on the floor */
            rate = 0.0;
            bal[BAL_RATE_CAVITATION] -= Q[n];
            en[E_CAVITATION] += gauge * Q[n];
        }
        dx[n] = rate;
        bal[BAL_RATE_COMPRESSION] += V[n] / beta * rate;
        /* (p - p_t) dp/dt times each share of the compliance V/beta + C */
        const double w = gauge * rate * V[n], inverse_mixture = 1.0 / beta_e;
        const double air = w * (inverse_mixture - inverse_liquid); /* 0 exactly for air-free oil */
        en[E_OIL] += w * inverse_liquid;
        en[E_AIR] += air;
        if (air > 0.0) en[E_AIR_IN] += air;
        else en[E_AIR_OUT] -= air;
        if (beta != beta_e) en[E_HOSE] += w * (1.0 / beta - inverse_mixture);
        en[E_ACCUMULATOR] += gauge * rate * C[n];
    }
    bal[BAL_HELD] = held;
    en[CIRCUIT_ENERGY_HELD] = held_energy;
}

/* Component c's partials at node pressures pn (evaluate with its Jacobian, then its
 * jacobian function); its rates and outputs go to dx, y; p receives its port pressures. */
static void component_partials(const ModelData *m, int c, const double *pn, const double *x, const double *u,
                               double *dx, double *y, ComponentIO *io, ComponentJacobian *P, double *p) {
    const CircuitComponent *cc = &circuit_components[c];
    evaluate_component(m, c, pn, x, u, dx, y, io, 1);
    memset(P, 0, sizeof *P);
    memcpy(P->dq_dp, io->dq_dp, sizeof P->dq_dp);
    for (int k = 0; k < cc->type->n_ports; k++) { /* evaluate_component's port pressures */
        const int n = cc->port_node[k];
        p[k] = n == CIRCUIT_TANK ? m->g.tank_pressure : pn[n];
    }
    io->p = p;
    cc->type->jacobian(io, P);
}

/* dp_root/dt of the algebraic nodes (circuit.h): R(p_s, y) = 0 along the trajectory gives
 * J_ss dp_s/dt = -(dR/dy) dy/dt, y the lumped pressures (their slope 0 on the cavitation
 * floor) and the component states with their rates dx (inputs are held between calls);
 * J_ss and dR/dy are the group components' analytic partials at the roots, taken a time
 * tau ahead on the other states (tau: no state moves by 1e-9 of its scale), so that at a
 * kink a state sits on (a spool at rest on U = 0, whose Jacobian gives the mean of the two
 * one-sided slopes) the rate is the one-sided derivative along the trajectory, as an
 * importer's integrator sees it just after, and not a value it never meets again. */
static void algebraic_rates(const ModelData *m, const CircuitPlan *plan, const double *pn, const double *x,
                            const double *u, double *dx) {
    double dxs[CIRCUIT_N_X_STORAGE], ys[CIRCUIT_N_Y_STORAGE], w[CIRCUIT_N_NODES_STORAGE];
    double xt[CIRCUIT_N_X_STORAGE], pt[CIRCUIT_N_NODES_STORAGE];
    double r[CIRCUIT_N_NODES_STORAGE], J[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE];
    const double fl = m->g.oil.cavitation_pressure;
    double fastest = 0.0;
    for (int i = 0; i < CIRCUIT_N_X; i++) {
        if (i < CIRCUIT_N_NODES && plan->algebraic[i]) continue;
        const double rate = fabs(dx[i]) / fmax(fabs(x[i]), i < CIRCUIT_N_NODES ? 1e5 : 1.0);
        if (rate > fastest) fastest = rate;
    }
    const double tau = fastest > 0.0 ? 1e-9 / fastest : 0.0;
    for (int i = 0; i < CIRCUIT_N_X; i++)
        xt[i] = (i < CIRCUIT_N_NODES && plan->algebraic[i]) ? x[i] : x[i] + tau * dx[i];
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        w[n] = (!plan->algebraic[n] && x[n] > fl) ? dx[n] : 0.0;
        pt[n] = plan->algebraic[n] ? pn[n] : floored(xt[n], fl);
    }
    for (int gi = 0; gi < plan->n_groups; gi++) {
        Group g = group_of_plan(plan, gi);
        const int ng = g.n_nodes;
        for (int i = 0; i < ng; i++) r[i] = 0.0;
        for (int i = 0; i < ng * ng; i++) J[i] = 0.0;
        for (int i = 0; i < g.n_comps; i++) {
            const int c = g.comps[i];
            const CircuitComponent *cc = &circuit_components[c];
            const int n_states = cc->type->n_states;
            ComponentIO io;
            ComponentJacobian P;
            double p[CIRCUIT_MAX_PORTS];
            int moving = 0; /* its states move: their flow partials are needed (its jacobian) */
            for (int s = 0; s < n_states; s++) moving |= dx[cc->x + s] != 0.0;
            evaluate_component(m, c, pt, xt, u, dxs, ys, &io, 1);
            if (moving) { /* only dq_dx is read here: the one block its jacobian must find zeroed */
                memset(P.dq_dx, 0, sizeof P.dq_dx);
                for (int k = 0; k < cc->type->n_ports; k++) {
                    const int n = cc->port_node[k];
                    p[k] = n == CIRCUIT_TANK ? m->g.tank_pressure : pt[n];
                }
                io.p = p;
                cc->type->jacobian(&io, &P);
            }
            for (int k = 0; k < cc->type->n_ports; k++) {
                const int row = row_of(&g, cc->port_node[k]);
                if (row < 0) continue;
                for (int l = 0; l < cc->type->n_ports; l++) {
                    const int j = cc->port_node[l], col = row_of(&g, j);
                    if (col >= 0) J[row * ng + col] += io.dq_dp[k][l];
                    else if (j >= 0) r[row] -= io.dq_dp[k][l] * w[j];
                }
                if (moving)
                    for (int s = 0; s < n_states; s++) r[row] -= P.dq_dx[k][s] * dx[cc->x + s];
            }
        }
        const int ok = solve_linear(ng, J, r);
        for (int i = 0; i < ng; i++) dx[g.nodes[i]] = ok && isfinite(r[i]) ? r[i] : 0.0;
    }
}

int circuit_evaluate(const ModelData *m, const CircuitPlan *plan, const double *u, double *x, double *dx,
                     double *y, int mode) {
    CircuitPlan own;
    if (!plan) {
        circuit_plan(m, NULL, &own);
        plan = &own;
    }
    const double fl = m->g.oil.cavitation_pressure;
    double pn[CIRCUIT_N_NODES_STORAGE], iterations[CIRCUIT_N_NODES_STORAGE];
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        pn[n] = floored(x[n], fl);
        iterations[n] = 0.0;
    }
    int status = 0;
    ComponentMemo memo[CIRCUIT_N_COMPONENTS_STORAGE];
    if (plan->any) {
        for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) memo[c].valid = 0;
        status = solve_algebraic_nodes(m, plan, pn, x, u, dx, y, iterations, memo);
        if (!(mode & CIRCUIT_EXCHANGE))
            for (int n = 0; n < CIRCUIT_N_NODES; n++) if (plan->algebraic[n]) x[n] = pn[n];
    }
    assemble(m, plan, pn, x, u, dx, y, iterations, (mode & CIRCUIT_OUTPUTS) != 0, plan->any ? memo : NULL);
    if (plan->any && (mode & CIRCUIT_EXCHANGE)) algebraic_rates(m, plan, pn, x, u, dx);
    return status;
}

int circuit_initial_balance(ModelData *m, const int *balance) {
    CircuitPlan plan;
    double pn[CIRCUIT_N_NODES_STORAGE], iterations[CIRCUIT_N_NODES_STORAGE];
    circuit_plan(m, balance, &plan);
    for (int n = 0; n < CIRCUIT_N_NODES; n++) pn[n] = floored(m->x[n], m->g.oil.cavitation_pressure);
    const int status = solve_algebraic_nodes(m, &plan, pn, m->x, m->in, m->dx, m->y, iterations, NULL);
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
        if (method_is_algebraic(m, n)) continue;
        const double l = beta / vmin[n] * slope[n];
        if (l > lambda) {
            lambda = l;
            /* the way out is a rebuild: the declared ModelStructure dependencies cover the methods
             * the FMU is built with (fmu_build/dependencies.py), not a lumped node made algebraic */
            if (what) snprintf(what, what_len, "the lumped node %s, oil.bulkModulus / its smallest volume "
                               "x the steepest flow slope into it (valve and orifice coefficients raise it, "
                               "orifice.laminarPressureDrop and volumes lower it); for a small volume rebuild "
                               "the FMU with %s = 1, singular perturbation",
                               circuit_nodes[n].pressure_name, circuit_nodes[n].method_name);
        }
    }
    return lambda;
}

/* ---- Jacobian (circuit.h) ------------------------------------------------------- */

int circuit_lu_factor(int n, double *A, int *piv) {
    for (int col = 0; col < n; col++) {
        int p = col;
        for (int row = col + 1; row < n; row++)
            if (fabs(A[row * n + col]) > fabs(A[p * n + col])) p = row;
        piv[col] = p;
        if (!(fabs(A[p * n + col]) > 0.0)) return 0;
        if (p != col)
            for (int k = 0; k < n; k++) {
                const double t = A[col * n + k]; A[col * n + k] = A[p * n + k]; A[p * n + k] = t;
            }
        for (int row = col + 1; row < n; row++) {
            const double f = (A[row * n + col] /= A[col * n + col]);
            if (f == 0.0) continue; /* a zero below the pivot (the matrices are sparse): nothing to eliminate */
            for (int k = col + 1; k < n; k++) A[row * n + k] -= f * A[col * n + k];
        }
    }
    return 1;
}

void circuit_lu_solve(int n, const double *A, const int *piv, double *b) {
    /* the factor swapped whole rows (its multipliers too): P A = L U with P the swaps in
     * order, so b takes every swap first, then the substitutions */
    for (int col = 0; col < n; col++)
        if (piv[col] != col) { const double t = b[col]; b[col] = b[piv[col]]; b[piv[col]] = t; }
    for (int row = 1; row < n; row++) { /* b[row] -= A[row][col] b[col] for col = 0, 1, ... in turn */
        double s = b[row];
        for (int col = 0; col < row; col++) s -= A[row * n + col] * b[col];
        b[row] = s;
    }
    for (int row = n - 1; row >= 0; row--) {
        double s = b[row];
        for (int k = row + 1; k < n; k++) s -= A[row * n + k] * b[k];
        b[row] = s / A[row * n + row];
    }
}

/* Evaluate every component at L->pn with its Jacobian; sum the nodes' Q, V, C. */
static void linearize_components(const ModelData *m, const double *x, double *y, CircuitLinearization *L) {
    ComponentIO io;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        L->Q[n] = 0.0;
        L->V[n] = m->par[circuit_nodes[n].V];
        L->C[n] = 0.0;
    }
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        double p[CIRCUIT_MAX_PORTS];
        component_partials(m, c, L->pn, x, m->in, L->dx, y, &io, &L->comp[c], p);
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int n = cc->port_node[k];
            if (n < 0) continue;
            L->Q[n] += io.q[k];
            L->V[n] += io.volume[k];
            L->C[n] += io.compliance[k];
        }
    }
}

static void node_rates(const ModelData *m, CircuitLinearization *L);

int circuit_linearize(const ModelData *m, CircuitLinearization *L) {
    const OilParams *oil = &m->g.oil;
    const double fl = oil->cavitation_pressure;
    double x[CIRCUIT_N_X_STORAGE], y[CIRCUIT_N_Y_STORAGE], iterations[CIRCUIT_N_NODES_STORAGE];
    memcpy(x, m->x, sizeof x);
    circuit_plan(m, NULL, &L->plan);
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        L->pn[n] = floored(x[n], fl);
        L->dpn_dx[n] = (!L->plan.algebraic[n] && x[n] > fl) ? 1.0 : 0.0;
    }
    int status = 0;
    if (L->plan.any)
        status = solve_algebraic_nodes(m, &L->plan, L->pn, x, m->in, L->dx, y, iterations, NULL);
    linearize_components(m, x, y, L);
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        const CircuitNode *node = &circuit_nodes[n];
        const double beta_e = oil_bulk_modulus(oil, L->pn[n]);
        const double share = node->hose ? m->par[node->V] / L->V[n] : 0.0;
        double db_dbe, db_dshare;
        L->beta[n] = oil_bulk_modulus_with_hose(oil, beta_e, share);
        oil_bulk_modulus_with_hose_slopes(oil, beta_e, share, &db_dbe, &db_dshare);
        L->dbeta_dp[n] = db_dbe * oil_bulk_modulus_slope(oil, L->pn[n]);
        L->dbeta_dV[n] = node->hose ? -db_dshare * m->par[node->V] / (L->V[n] * L->V[n]) : 0.0;
        L->held[n] = 0;
        L->rate[n] = 0.0;
        if (L->plan.algebraic[n]) continue;
        const double b = L->beta[n];
        double rate = L->C[n] == 0.0 ? b / L->V[n] * L->Q[n] : L->Q[n] / (L->V[n] / b + L->C[n]);
        if (x[n] <= fl && rate < 0.0) { rate = 0.0; L->held[n] = 1; }
        L->rate[n] = L->dx[n] = rate;
    }
    /* factorise each group's J_ss = d R / d p_s (the Newton matrix of solve_group) */
    int at = 0;
    for (int gi = 0; gi < L->plan.n_groups; gi++) {
        Group g = group_of_plan(&L->plan, gi);
        const int ng = g.n_nodes;
        double *A = L->lu + at;
        L->lu_start[gi] = at;
        for (int i = 0; i < ng * ng; i++) A[i] = 0.0;
        for (int i = 0; i < g.n_comps; i++) {
            const int c = g.comps[i];
            const CircuitComponent *cc = &circuit_components[c];
            for (int k = 0; k < cc->type->n_ports; k++) {
                const int row = row_of(&g, cc->port_node[k]);
                if (row < 0) continue;
                for (int l = 0; l < cc->type->n_ports; l++) {
                    const int col = row_of(&g, cc->port_node[l]);
                    if (col >= 0) A[row * ng + col] += L->comp[c].dq_dp[k][l];
                }
            }
        }
        L->singular[gi] = !circuit_lu_factor(ng, A, L->pivot + L->plan.node_start[gi]);
        at += ng * ng;
    }
    L->lu_start[L->plan.n_groups] = at;
    node_rates(m, L);
    return status;
}

/* 1 if component c sees no seed: its port pressures' (dp), its states' and inputs'
 * all 0. Its partials then add nothing, so a column of the Jacobian costs only the
 * components its known reaches through the circuit graph. */
static inline int unseeded(const CircuitComponent *cc, const double *dp, const double *seed_x, const double *seed_u) {
    const ComponentType *t = cc->type;
    for (int k = 0; k < t->n_ports; k++) if (cc->port_node[k] >= 0 && dp[cc->port_node[k]] != 0.0) return 0;
    for (int i = 0; i < t->n_states; i++) if (seed_x[cc->x + i] != 0.0) return 0;
    for (int j = 0; j < t->n_inputs; j++) if (seed_u[cc->u + j] != 0.0) return 0;
    return 1;
}

/* Node pressure seeds dp: the lumped nodes' from seed_x, then each algebraic group's
 * root from the implicit function theorem, dp_s = -J_ss^-1 (the group's inflow seed
 * with dp_s = 0). */
static void pressure_seeds(const ModelData *m, const CircuitLinearization *L, const double *seed_x,
                           const double *seed_u, double *dp) {
    for (int n = 0; n < CIRCUIT_N_NODES; n++) dp[n] = L->dpn_dx[n] * seed_x[n];
    for (int gi = 0; gi < L->plan.n_groups; gi++) {
        Group g = group_of_plan(&L->plan, gi);
        double r[CIRCUIT_N_NODES_STORAGE];
        int seeded = 0;
        for (int i = 0; i < g.n_nodes; i++) r[i] = 0.0;
        for (int i = 0; i < g.n_comps; i++) {
            const int c = g.comps[i];
            const CircuitComponent *cc = &circuit_components[c];
            const ComponentJacobian *J = &L->comp[c];
            if (unseeded(cc, dp, seed_x, seed_u)) continue; /* the group's own dp are 0 here */
            seeded = 1;
            for (int k = 0; k < cc->type->n_ports; k++) {
                const int row = row_of(&g, cc->port_node[k]);
                if (row < 0) continue;
                double s = 0.0;
                for (int l = 0; l < cc->type->n_ports; l++) {
                    const int j = cc->port_node[l];
                    if (j >= 0) s += J->dq_dp[k][l] * dp[j]; /* 0 for the group's own nodes */
                }
                for (int i2 = 0; i2 < cc->type->n_states; i2++) s += J->dq_dx[k][i2] * seed_x[cc->x + i2];
                for (int j2 = 0; j2 < cc->type->n_inputs; j2++) s += J->dq_du[k][j2] * seed_u[cc->u + j2];
                r[row] += s;
            }
        }
        if (!seeded) continue; /* dp of its nodes stays 0 */
        if (!L->singular[gi]) circuit_lu_solve(g.n_nodes, L->lu + L->lu_start[gi], L->pivot + L->plan.node_start[gi], r);
        for (int i = 0; i < g.n_nodes; i++) dp[g.nodes[i]] = L->singular[gi] ? 0.0 : -r[i];
    }
    (void)m;
}

/* L->dp_dt: the node pressures' rates at the point, a lumped one's (0 on the cavitation
 * floor, dpn_dx) and a root's S f (pressure_seeds along the other states' rates): the
 * direction the algebraic slots' rates are taken along (algebraic_rates, root_curvature). */
static void node_rates(const ModelData *m, CircuitLinearization *L) {
    double w[CIRCUIT_N_X_STORAGE], zero_u[CIRCUIT_N_IN_STORAGE];
    for (int i = 0; i < CIRCUIT_N_X; i++) w[i] = (i < CIRCUIT_N_NODES && L->plan.algebraic[i]) ? 0.0 : L->dx[i];
    for (int j = 0; j < CIRCUIT_N_IN; j++) zero_u[j] = 0.0;
    pressure_seeds(m, L, w, zero_u, L->dp_dt);
}

/* The curvature of the roots along a seed: the part of d(dp_s/dt) that the laws' second
 * derivatives give. With W = (dp/dt, dx/dt, du = 0) the trajectory's direction and
 * sigma = (dp, seed_x, seed_u) the seed's (dp the pressures' seeds, roots' included),
 * differentiating J_ss dp_s/dt + (dR/dy) dy/dt = 0 along sigma gives
 *   d(dp_s/dt) = -J_ss^-1 ((dR/dy) d(dy/dt) + R''[sigma, W]),
 * R''[sigma, W] = sum over the group's components of their flow_curvature. The first
 * term is pressure_seeds along the rates' seeds; this adds -J_ss^-1 R''[sigma, W]. */
static void root_curvature(const ModelData *m, const CircuitLinearization *L, const double *dp,
                           const double *seed_x, const double *seed_u, double *droot) {
    for (int gi = 0; gi < L->plan.n_groups; gi++) {
        Group g = group_of_plan(&L->plan, gi);
        double r[CIRCUIT_N_NODES_STORAGE];
        int seeded = 0;
        if (L->singular[gi]) continue;
        for (int i = 0; i < g.n_nodes; i++) r[i] = 0.0;
        for (int i = 0; i < g.n_comps; i++) {
            const int c = g.comps[i];
            const CircuitComponent *cc = &circuit_components[c];
            const ComponentType *t = cc->type;
            if (unseeded(cc, dp, seed_x, seed_u)) continue; /* R'' is linear in sigma */
            ComponentDirection a, b;
            ComponentIO io;
            double p[CIRCUIT_MAX_PORTS], q2[CIRCUIT_MAX_PORTS];
            memset(&a, 0, sizeof a);
            memset(&b, 0, sizeof b);
            for (int k = 0; k < t->n_ports; k++) {
                const int n = cc->port_node[k];
                p[k] = n == CIRCUIT_TANK ? m->g.tank_pressure : L->pn[n];
                a.p[k] = n >= 0 ? dp[n] : 0.0;
                b.p[k] = n >= 0 ? L->dp_dt[n] : 0.0;
            }
            for (int s = 0; s < t->n_states; s++) {
                a.x[s] = seed_x[cc->x + s];
                b.x[s] = L->dx[cc->x + s];
            }
            for (int j = 0; j < t->n_inputs; j++) a.u[j] = seed_u[cc->u + j];
            io.p = p;
            io.par = m->par + cc->par;
            io.x = m->x + cc->x;
            io.u = m->in + cc->u;
            io.g = &m->g;
            t->flow_curvature(&io, &a, &b, q2);
            for (int k = 0; k < t->n_ports; k++) {
                const int row = row_of(&g, cc->port_node[k]);
                if (row >= 0) r[row] += q2[k];
            }
            seeded = 1;
        }
        if (!seeded) continue;
        circuit_lu_solve(g.n_nodes, L->lu + L->lu_start[gi], L->pivot + L->plan.node_start[gi], r);
        for (int i = 0; i < g.n_nodes; i++) droot[g.nodes[i]] -= r[i];
    }
}

/* The rates of the lumped nodes, (V/beta + C) dp/dt = Q with beta = beta(p, V):
 * d rate = (dQ - rate dD) / D, dD = dV/beta - V dbeta/beta^2 + dC. Node locals too. */
static void node_seeds(const CircuitLinearization *L, const double *dp, const double *dQ, const double *dV,
                       const double *dC, double *d_dx, double *d_y) {
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        double *out = d_y + circuit_nodes[n].y;
        if (dp[n] == 0.0 && dQ[n] == 0.0 && dV[n] == 0.0 && dC[n] == 0.0) { /* not reached by the seed */
            out[NODE_OUT_VOLUME] = out[NODE_OUT_BETA] = out[NODE_OUT_ITERATIONS] = 0.0;
            if (!L->plan.algebraic[n]) d_dx[n] = 0.0;
            continue;
        }
        const double b = L->beta[n];
        const double db = L->dbeta_dp[n] * dp[n] + L->dbeta_dV[n] * dV[n];
        out[NODE_OUT_VOLUME] = dV[n];
        out[NODE_OUT_BETA] = db;
        out[NODE_OUT_ITERATIONS] = 0.0;
        if (L->plan.algebraic[n]) continue;
        const double D = L->V[n] / b + L->C[n];
        const double dD = dV[n] / b - L->V[n] * db / (b * b) + dC[n];
        d_dx[n] = L->held[n] ? 0.0 : (dQ[n] - L->rate[n] * dD) / D;
    }
}

/* Every rate and output seed. An algebraic slot's rate is its root's time derivative
 * S f (S = d p_s / d(other states), f their rates, circuit.h); its seed is d(S f) =
 * S df + (dS) f: S df from the components' first derivatives (pressure_seeds along the
 * rates' seeds), (dS) f, the root's curvature, from their second (root_curvature). */
void circuit_linearization_apply(const ModelData *m, const CircuitLinearization *L, const double *seed_x,
                                 const double *seed_u, double *d_dx, double *d_y) {
    double dp[CIRCUIT_N_NODES_STORAGE], dQ[CIRCUIT_N_NODES_STORAGE], dV[CIRCUIT_N_NODES_STORAGE];
    double dC[CIRCUIT_N_NODES_STORAGE];
    pressure_seeds(m, L, seed_x, seed_u, dp);
    for (int n = 0; n < CIRCUIT_N_NODES; n++) dQ[n] = dV[n] = dC[n] = 0.0;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        const ComponentType *t = cc->type;
        const ComponentJacobian *J = &L->comp[c];
        double dpc[CIRCUIT_MAX_PORTS];
        const double *sx = seed_x + cc->x, *su = seed_u + cc->u;
        if (unseeded(cc, dp, seed_x, seed_u)) {
            for (int i = 0; i < t->n_states; i++) d_dx[cc->x + i] = 0.0;
            for (int o = 0; o < t->n_outputs; o++) d_y[cc->y + o] = 0.0;
            continue;
        }
        for (int k = 0; k < t->n_ports; k++) dpc[k] = cc->port_node[k] >= 0 ? dp[cc->port_node[k]] : 0.0;
        for (int k = 0; k < t->n_ports; k++) {
            const int n = cc->port_node[k];
            if (n < 0) continue;
            double q = 0.0, v = 0.0;
            for (int l = 0; l < t->n_ports; l++) q += J->dq_dp[k][l] * dpc[l];
            for (int i = 0; i < t->n_states; i++) q += J->dq_dx[k][i] * sx[i];
            for (int j = 0; j < t->n_inputs; j++) { q += J->dq_du[k][j] * su[j]; v += J->dvolume_du[k][j] * su[j]; }
            dQ[n] += q;
            dV[n] += v;
            dC[n] += J->dcompliance_dp[k] * dpc[k];
        }
        for (int i = 0; i < t->n_states; i++) {
            double s = 0.0;
            for (int k = 0; k < t->n_ports; k++) s += J->ddx_dp[i][k] * dpc[k];
            for (int i2 = 0; i2 < t->n_states; i2++) s += J->ddx_dx[i][i2] * sx[i2];
            for (int j = 0; j < t->n_inputs; j++) s += J->ddx_du[i][j] * su[j];
            d_dx[cc->x + i] = s;
        }
        for (int o = 0; o < t->n_outputs; o++) {
            double s = 0.0;
            for (int k = 0; k < t->n_ports; k++) s += J->dy_dp[o][k] * dpc[k];
            for (int i = 0; i < t->n_states; i++) s += J->dy_dx[o][i] * sx[i];
            for (int j = 0; j < t->n_inputs; j++) s += J->dy_du[o][j] * su[j];
            d_y[cc->y + o] = s;
        }
    }
    node_seeds(L, dp, dQ, dV, dC, d_dx, d_y);
    if (L->plan.any) {
        double df[CIRCUIT_N_X_STORAGE], zero_u[CIRCUIT_N_IN_STORAGE], droot[CIRCUIT_N_NODES_STORAGE];
        for (int i = 0; i < CIRCUIT_N_X; i++) df[i] = (i < CIRCUIT_N_NODES && L->plan.algebraic[i]) ? 0.0 : d_dx[i];
        for (int j = 0; j < CIRCUIT_N_IN; j++) zero_u[j] = 0.0;
        pressure_seeds(m, L, df, zero_u, droot);
        root_curvature(m, L, dp, seed_x, seed_u, droot);
        for (int n = 0; n < CIRCUIT_N_NODES; n++) if (L->plan.algebraic[n]) d_dx[n] = droot[n];
    }
}

/* ---- many seeds in one pass (circuit_linearization_block) -------------------- */

#define NO_OWNER (-1 - CIRCUIT_N_NODES_STORAGE) /* a y entry of neither a component nor a node */

/* Seeds of a block of columns, each a unit seed of one state or one input. */
typedef struct {
    int n_cols;
    int col_of_x[CIRCUIT_N_X_STORAGE];  /* the column seeding state i, or -1 */
    int col_of_u[CIRCUIT_N_IN_STORAGE]; /* the column seeding input j, or -1 */
} BlockSeeds;

/* acc[k] += the seed of component c's port flow q[port] in column k, with S[n][k] the node
 * pressures' seeds (the flow's row of pressure_seeds and circuit_linearization_apply). */
static void add_port_flow(const CircuitComponent *cc, const ComponentJacobian *J, int port, const BlockSeeds *B,
                          double S[][CIRCUIT_BLOCK_COLUMNS], double *acc) {
    const ComponentType *t = cc->type;
    for (int l = 0; l < t->n_ports; l++) {
        const int j = cc->port_node[l];
        if (j < 0 || J->dq_dp[port][l] == 0.0) continue;
        for (int k = 0; k < B->n_cols; k++) acc[k] += J->dq_dp[port][l] * S[j][k];
    }
    for (int i = 0; i < t->n_states; i++) {
        const int k = B->col_of_x[cc->x + i];
        if (k >= 0) acc[k] += J->dq_dx[port][i];
    }
    for (int i = 0; i < t->n_inputs; i++) {
        const int k = B->col_of_u[cc->u + i];
        if (k >= 0) acc[k] += J->dq_du[port][i];
    }
}

/* out[k] = the seed of a law with partials d_dp (by port), d_dx, d_du of component c. */
static void component_row(const CircuitComponent *cc, const double *d_dp, const double *d_dx, const double *d_du,
                          const BlockSeeds *B, double S[][CIRCUIT_BLOCK_COLUMNS], double *out) {
    const ComponentType *t = cc->type;
    for (int k = 0; k < B->n_cols; k++) out[k] = 0.0;
    for (int l = 0; l < t->n_ports; l++) {
        const int j = cc->port_node[l];
        if (j < 0 || d_dp[l] == 0.0) continue;
        for (int k = 0; k < B->n_cols; k++) out[k] += d_dp[l] * S[j][k];
    }
    for (int i = 0; i < t->n_states; i++) {
        const int k = B->col_of_x[cc->x + i];
        if (k >= 0) out[k] += d_dx[i];
    }
    for (int i = 0; i < t->n_inputs; i++) {
        const int k = B->col_of_u[cc->u + i];
        if (k >= 0) out[k] += d_du[i];
    }
}

/* S[n][k]: the node pressures' seeds, as pressure_seeds column by column: a lumped node's
 * dpn_dx on its own column, each group's roots from the implicit function theorem in the
 * plan's order (a later group sees the earlier groups' roots). */
static void block_pressure_seeds(const CircuitLinearization *L, const BlockSeeds *B,
                                 double S[][CIRCUIT_BLOCK_COLUMNS]) {
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        for (int k = 0; k < B->n_cols; k++) S[n][k] = 0.0;
        if (B->col_of_x[n] >= 0) S[n][B->col_of_x[n]] = L->dpn_dx[n];
    }
    for (int gi = 0; gi < L->plan.n_groups; gi++) {
        Group g = group_of_plan(&L->plan, gi);
        double r[CIRCUIT_N_NODES_STORAGE][CIRCUIT_BLOCK_COLUMNS], column[CIRCUIT_N_NODES_STORAGE];
        if (L->singular[gi]) continue; /* every path shut: its roots' seeds stay 0 */
        for (int i = 0; i < g.n_nodes; i++)
            for (int k = 0; k < B->n_cols; k++) r[i][k] = 0.0;
        for (int i = 0; i < g.n_comps; i++) {
            const CircuitComponent *cc = &circuit_components[g.comps[i]];
            for (int port = 0; port < cc->type->n_ports; port++) {
                const int row = row_of(&g, cc->port_node[port]);
                if (row >= 0) add_port_flow(cc, &L->comp[g.comps[i]], port, B, S, r[row]);
            }
        }
        for (int k = 0; k < B->n_cols; k++) {
            for (int i = 0; i < g.n_nodes; i++) column[i] = r[i][k];
            circuit_lu_solve(g.n_nodes, L->lu + L->lu_start[gi], L->pivot + L->plan.node_start[gi], column);
            for (int i = 0; i < g.n_nodes; i++) S[g.nodes[i]][k] = -column[i];
        }
    }
}

/* circuit.h. The same sums as circuit_linearization_apply, with every seed of a block carried
 * through each component's partials at once. */
int circuit_linearization_block(const ModelData *m, const CircuitLinearization *L, int n_cols, const int *col_x,
                                const int *col_u, int n_rows, const int *row_dx, const int *row_y, double *out,
                                int stride) {
    BlockSeeds B;
    double S[CIRCUIT_N_NODES_STORAGE][CIRCUIT_BLOCK_COLUMNS], dQ[CIRCUIT_N_NODES_STORAGE][CIRCUIT_BLOCK_COLUMNS];
    double dV[CIRCUIT_N_NODES_STORAGE][CIRCUIT_BLOCK_COLUMNS], dC[CIRCUIT_N_NODES_STORAGE][CIRCUIT_BLOCK_COLUMNS];
    int owner_x[CIRCUIT_N_X_STORAGE], owner_y[CIRCUIT_N_Y_STORAGE]; /* a component, or -1 - node */
    if (n_cols < 0 || n_cols > CIRCUIT_BLOCK_COLUMNS) return -1;
    for (int r = 0; r < n_rows; r++)
        if (row_dx[r] >= 0 && row_dx[r] < CIRCUIT_N_NODES && L->plan.algebraic[row_dx[r]]) return -1;
    B.n_cols = n_cols;
    for (int i = 0; i < CIRCUIT_N_X; i++) B.col_of_x[i] = -1;
    for (int j = 0; j < CIRCUIT_N_IN; j++) B.col_of_u[j] = -1;
    for (int k = 0; k < n_cols; k++) {
        if (col_x[k] >= 0) {
            if (B.col_of_x[col_x[k]] >= 0) return -1; /* a repeated seed */
            B.col_of_x[col_x[k]] = k;
        } else {
            if (B.col_of_u[col_u[k]] >= 0) return -1;
            B.col_of_u[col_u[k]] = k;
        }
    }
    for (int i = 0; i < CIRCUIT_N_Y; i++) owner_y[i] = NO_OWNER; /* the books' locals: no law here */
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        owner_x[n] = -1 - n;
        for (int o = 0; o < NODE_N_OUTPUTS; o++) owner_y[circuit_nodes[n].y + o] = -1 - n;
    }
    block_pressure_seeds(L, &B, S);
    for (int n = 0; n < CIRCUIT_N_NODES; n++)
        for (int k = 0; k < n_cols; k++) dQ[n][k] = dV[n][k] = dC[n][k] = 0.0;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        const ComponentType *t = cc->type;
        const ComponentJacobian *J = &L->comp[c];
        for (int i = 0; i < t->n_states; i++) owner_x[cc->x + i] = c;
        for (int o = 0; o < t->n_outputs; o++) owner_y[cc->y + o] = c;
        for (int port = 0; port < t->n_ports; port++) {
            const int n = cc->port_node[port];
            if (n < 0) continue;
            add_port_flow(cc, J, port, &B, S, dQ[n]);
            for (int i = 0; i < t->n_inputs; i++) {
                const int k = B.col_of_u[cc->u + i];
                if (k >= 0) dV[n][k] += J->dvolume_du[port][i];
            }
            if (J->dcompliance_dp[port] != 0.0)
                for (int k = 0; k < n_cols; k++) dC[n][k] += J->dcompliance_dp[port] * S[n][k];
        }
    }
    for (int r = 0; r < n_rows; r++)
        if (row_dx[r] < 0 && row_y[r] >= 0 && owner_y[row_y[r]] == NO_OWNER) return -1;
    for (int r = 0; r < n_rows; r++) {
        double *row = out + (size_t)r * stride;
        if (row_dx[r] < 0 && row_y[r] < 0) continue; /* not a rate or output: the caller's */
        const int index = row_dx[r] >= 0 ? row_dx[r] : row_y[r];
        const int owner = row_dx[r] >= 0 ? owner_x[index] : owner_y[index];
        if (owner >= 0) { /* a component's state rate or output */
            const CircuitComponent *cc = &circuit_components[owner];
            const ComponentJacobian *J = &L->comp[owner];
            if (row_dx[r] >= 0) {
                const int i = index - cc->x;
                component_row(cc, J->ddx_dp[i], J->ddx_dx[i], J->ddx_du[i], &B, S, row);
            } else {
                const int o = index - cc->y;
                component_row(cc, J->dy_dp[o], J->dy_dx[o], J->dy_du[o], &B, S, row);
            }
            continue;
        }
        /* a node's rate (lumped: node_seeds' d rate = (dQ - rate dD) / D) or local */
        const int n = -1 - owner, local = row_dx[r] >= 0 ? -1 : index - circuit_nodes[n].y;
        const double b = L->beta[n], D = L->V[n] / b + L->C[n];
        for (int k = 0; k < n_cols; k++) {
            const double db = L->dbeta_dp[n] * S[n][k] + L->dbeta_dV[n] * dV[n][k];
            if (local == NODE_OUT_VOLUME) row[k] = dV[n][k];
            else if (local == NODE_OUT_BETA) row[k] = db;
            else if (local >= 0 || L->held[n]) row[k] = 0.0; /* the iterations; a held rate */
            else row[k] = (dQ[n][k] - L->rate[n] * (dV[n][k] / b - L->V[n] * db / (b * b) + dC[n][k])) / D;
        }
    }
    (void)m;
    return 0;
}

/* circuit.h. A port pressure's partial goes to its node's column: 1 for a root, and for a
 * lumped pressure 0 on the floor (dpn_dx). A lumped row is d rate = (dQ - rate dD) / D,
 * D = V/beta + C (node_seeds with state seeds: dV = 0, dbeta = dbeta/dp dp,
 * dC = dcompliance/dp dp). */
void circuit_state_jacobian(const ModelData *m, const CircuitLinearization *L, double *J) {
    const int N = CIRCUIT_N_X;
    double col[CIRCUIT_N_NODES_STORAGE], dC_dp[CIRCUIT_N_NODES_STORAGE];
    for (int i = 0; i < N * N; i++) J[i] = 0.0; /* node rows gather dQ first */
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        col[n] = L->plan.algebraic[n] ? 1.0 : L->dpn_dx[n];
        dC_dp[n] = 0.0;
    }
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        const ComponentType *t = cc->type;
        const ComponentJacobian *P = &L->comp[c];
        for (int k = 0; k < t->n_ports; k++) {
            const int n = cc->port_node[k];
            if (n < 0) continue;
            double *row = J + n * N;
            for (int l = 0; l < t->n_ports; l++) {
                const int j = cc->port_node[l];
                if (j >= 0) row[j] += P->dq_dp[k][l] * col[j];
            }
            for (int i = 0; i < t->n_states; i++) row[cc->x + i] += P->dq_dx[k][i];
            dC_dp[n] += P->dcompliance_dp[k] * col[n];
        }
        for (int i = 0; i < t->n_states; i++) {
            double *row = J + (cc->x + i) * N;
            for (int k = 0; k < t->n_ports; k++) {
                const int j = cc->port_node[k];
                if (j >= 0) row[j] += P->ddx_dp[i][k] * col[j];
            }
            for (int i2 = 0; i2 < t->n_states; i2++) row[cc->x + i2] += P->ddx_dx[i][i2];
        }
    }
    const double fl = m->g.oil.cavitation_pressure;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        double *row = J + n * N;
        if (L->plan.algebraic[n]) {
            if (L->pn[n] <= fl && L->Q[n] < 0.0) { /* pinned on the floor: dp = 0 */
                for (int j = 0; j < N; j++) row[j] = 0.0;
                row[n] = -1.0;
            }
            continue;
        }
        if (L->held[n]) {
            for (int j = 0; j < N; j++) row[j] = 0.0;
            continue;
        }
        const double b = L->beta[n], D = L->V[n] / b + L->C[n];
        row[n] -= L->rate[n] * (-L->V[n] * L->dbeta_dp[n] * col[n] / (b * b) + dC_dp[n]);
        for (int j = 0; j < N; j++) row[j] /= D;
    }
}

int circuit_switch_values(const ModelData *m, const CircuitPlan *plan, const double *x, double *z) {
    const double fl = m->g.oil.cavitation_pressure;
    int n = 0;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        if (!cc->type->switches) continue;
        double p[CIRCUIT_MAX_PORTS];
        int integrated = 0;
        for (int k = 0; k < cc->type->n_ports; k++) {
            const int j = cc->port_node[k];
            p[k] = j == CIRCUIT_TANK ? m->g.tank_pressure : floored(x[j], fl);
            integrated |= j >= 0 && !plan->algebraic[j];
        }
        if (!integrated) continue; /* between algebraic nodes: every stage's solve meets the law exactly */
        ComponentIO io;
        io.p = p;
        io.par = m->par + cc->par;
        io.g = &m->g;
        cc->type->switches(&io, z + n);
        n += cc->type->n_switches;
    }
    return n;
}
