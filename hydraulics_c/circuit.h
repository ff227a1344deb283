/* The circuit runtime: one C walker for every hydraulic circuit described as data.
 *
 * A circuit file (TOML, compiled by fmu_build.circuit) becomes static tables —
 * nodes, components with the node of each port and the offsets of their
 * parameters, states, inputs and outputs in ModelData — that this runtime walks.
 * No equation is generated: each component type is one C file of the library
 * (components/), called through the ComponentType table below.
 *
 * Nodes (hydraulic volumes) have a line (hose) volume V, a method and an
 * optional initial pressure:
 *   lumped (method 0), seed 001 eq. 11 with the volumes and compliances the
 *     components add:  (V/beta + C) dp/dt = sum_k Q_k,
 *     V = line volume + sum of component volumes (cylinder chambers A x + V_dead),
 *     C = sum of component compliances dV/dp (accumulators), Q_k the flows INTO
 *     the node (a cylinder adds -A dx/dt); beta = beta_e(p) of the oil in series
 *     with the hose compliance of the line share (oil.h);
 *   singular perturbation (method 1), seed 000: the volume is taken to zero and
 *     the pressure is the root of 0 = sum_k Q_k(p). Neighbouring algebraic nodes
 *     (joined by a component) form one group solved together by Newton with the
 *     components' analytic dQ/dp, safeguarded by a bracket and, for groups of
 *     more than one node, a nonlinear Gauss-Seidel fallback of bracketed scalar
 *     solves (each node's balance is monotone decreasing in its own pressure).
 * Every node has one slot in the state vector, so the number of states does not
 * depend on the methods (a runtime parameter). For an algebraic node that slot
 * holds the root, and what it means to an importer (circuit.c, circuit_evaluate):
 *   - Co-Simulation: the FMU owns its states; every RK4 stage solves the group
 *     (warm-started from the slot) and writes the root into the slot, so the
 *     output `<node>.p` is the exact root at the end of each step.
 *   - Model Exchange (and the Python binding's derivatives): the FMU never
 *     overwrites a state the importer owns. The physics always uses the root;
 *     the slot is only the solver's warm start, and its derivative is the root's
 *     time derivative along the trajectory, dp_root/dt = -J^-1 dR/dt (implicit
 *     function theorem, dR/dt = (dR/dy) dy/dt from the components' analytic
 *     partials along the other states' rates), so the importer's integrated slot follows
 *     the root to its own integration accuracy and its error control sees a
 *     smooth, consistent state instead of one that jumps under it.
 * Pressures are floored at oil.cavitationPressure before use, and a lumped
 * pressure on the floor is not allowed to fall further.
 */
#ifndef HYDRAULICS_CIRCUIT_H
#define HYDRAULICS_CIRCUIT_H

#include <stddef.h>
#include "oil.h"
#include "circuit_types.h"

#include "circuit_config.h" /* generated: CIRCUIT_N_* sizes */

/* The energy books' layout sizes (circuit_types.h, E_*), from this circuit's sizes. */
#define CIRCUIT_ENERGY_N_RATES (E_N_RATES + 2 * CIRCUIT_N_COMPONENTS + CIRCUIT_N_EDGES)
#define CIRCUIT_ENERGY_HELD (2 * CIRCUIT_ENERGY_N_RATES)

/* Everything the circuit is, as plain doubles (FMU state = memcpy). */
typedef struct {
    CircuitGlobals g;
    double par[CIRCUIT_N_PAR_STORAGE];
    double in[CIRCUIT_N_IN_STORAGE];
    double in_der[CIRCUIT_N_IN_STORAGE]; /* first time-derivatives of the inputs (fmi2SetRealInputDerivatives) */
    double x[CIRCUIT_N_X_STORAGE];       /* node pressures [0, CIRCUIT_N_NODES), then component states */
    double dx[CIRCUIT_N_X_STORAGE];
    double y[CIRCUIT_N_Y_STORAGE];       /* node locals, then component outputs */
} ModelData;

extern const CircuitNode circuit_nodes[CIRCUIT_N_NODES_STORAGE];
extern const CircuitComponent circuit_components[CIRCUIT_N_COMPONENTS_STORAGE];
extern const int circuit_adjacency[CIRCUIT_N_ADJACENCY_STORAGE];
extern const CircuitConstraint circuit_constraints[CIRCUIT_N_CONSTRAINTS_STORAGE];

extern const char *const circuit_output_names[CIRCUIT_N_Y_STORAGE]; /* public name of each y slot */

/* RK4 is stable for h |lambda| < 2.78 on the negative real axis. */
#define RK4_STABILITY_LIMIT 2.78
/* The sub-step law of doStep(h) (circuit_model.c, model_do_step):
 *   lambda = max(circuit_stiffest_eigenvalue at the step's start inputs,
 *                circuit_stiffest_eigenvalue at its end inputs),
 *   n_sub  = max(1, ceil(h / solver.internalStep),
 *                ceil(h lambda / (solver.stabilitySafety RK4_STABILITY_LIMIT))),
 *   n_sub equal sub-steps of h / n_sub, so every sub-step has
 *   dt <= solver.internalStep and dt lambda <= safety x RK4_STABILITY_LIMIT.
 * Why lambda at both ends suffices: the bound is an upper bound over the states
 * (smallest node volumes, steepest slopes over each component's range), so it depends
 * on parameters and inputs only; inside a step the inputs move from their start to
 * their end values (u_k + du tau; a stroke x_k + v tau + a tau^2/2, which no bound
 * reads). A component bound that reads an input must be monotone along that motion,
 * so its largest value is at an end; the shipped bounds read no input at all.
 * Why the default safety 0.5: the bound counts a lumped node's own flow slopes (the
 * Jacobian's diagonal); a component joining two lumped nodes adds an equal cross slope,
 * so by Gershgorin the true |lambda| reaches twice the bound, and the disc
 * |z + 1.39| <= 1.39 that dt lambda then lies in is inside RK4's stability region. The
 * cost of one doStep is n_sub sub-steps of four circuit evaluations each, plus the two
 * bound evaluations. A divisor of h as internalStep gives exactly h / internalStep
 * sub-steps (a remainder of 1e-9 of a sub-step is rounding). */
/* A doStep needing more RK4 sub-steps than this is refused, naming h, lambda and the
 * parameters: an importer must never hang. */
#define CIRCUIT_MAX_SUBSTEPS 100000

/* Which nodes are algebraic and how they group (neighbouring algebraic nodes, joined
 * by a component, are solved together), with each group's components. It follows
 * from the node methods alone, so a doStep builds it once for all its stages. */
typedef struct {
    int any;                                          /* some node is algebraic */
    int n_groups;
    int algebraic[CIRCUIT_N_NODES_STORAGE];           /* 1: solved from its flow balance */
    int group_of[CIRCUIT_N_NODES_STORAGE];            /* its group, or -1 */
    int slot[CIRCUIT_N_NODES_STORAGE];                /* its position in its group */
    int node_start[CIRCUIT_N_NODES_STORAGE + 1];      /* group g: nodes[node_start[g] .. node_start[g+1]) */
    int nodes[CIRCUIT_N_NODES_STORAGE];
    int comp_start[CIRCUIT_N_NODES_STORAGE + 1];      /* group g: comps[comp_start[g] .. comp_start[g+1]) */
    int comps[CIRCUIT_N_ADJACENCY_STORAGE];
} CircuitPlan;

/* The plan for the nodes marked in algebraic[] (NULL: the nodes whose method is
 * singular perturbation). */
void circuit_plan(const ModelData *m, const int *algebraic, CircuitPlan *plan);

/* Evaluation modes (bits): a CS stage (0) writes algebraic roots into the state
 * slots and gives them a zero rate; an exchange evaluation (ME, the binding) leaves
 * the slots to the importer and gives them the root's time derivative. With
 * CIRCUIT_OUTPUTS the locals only an importer reads (an algebraic node's beta) are
 * computed too; RK4's inner stages skip them. */
enum { CIRCUIT_STAGE = 0, CIRCUIT_EXCHANGE = 1, CIRCUIT_OUTPUTS = 2 };

/* Rates dx and outputs y at states x and inputs u (arrays laid out as ModelData's),
 * for a plan of m's node methods (NULL: made here). Returns 0, or -1 if an algebraic
 * group has no root in its bracket. */
int circuit_evaluate(const ModelData *m, const CircuitPlan *plan, const double *u, double *x, double *dx,
                     double *y, int mode);

/* model_derivatives with the algebraic slots held by the model (root written into
 * m->x, rate 0): for the monolithic coupling's integrators (circuit_model.c). */
int circuit_integrated_derivatives(ModelData *m, double t, char *msg, size_t msg_len);

/* Initial pressures of the nodes marked in balance[]: their flow balance with the
 * other states as they are (roots written into m->x). 0, or -1 without a root. */
int circuit_initial_balance(ModelData *m, const int *balance);

/* ---- Jacobian -----------------------------------------------------------------
 * The circuit's linearisation at its states x and inputs u: every component's
 * ComponentJacobian at the node pressures of the point (algebraic roots solved), and
 * per node what the rate law (V/beta + C) dp/dt = sum Q needs to be differentiated,
 * beta = beta(p, V) included (oil_bulk_modulus_slope, hose share V_line/V). An
 * algebraic group's root p_s(x, u) of R(p_s, x, u) = 0 has the sensitivity
 * dp_s = -J_ss^-1 (dR/dx dx + dR/du du) (implicit function theorem, J_ss the same flow-
 * balance Jacobian as its Newton solve), kept factorised. Fixed-size storage, no
 * allocation. */
typedef struct {
    CircuitPlan plan;
    double pn[CIRCUIT_N_NODES_STORAGE];       /* node pressures used (floored, roots) */
    double dpn_dx[CIRCUIT_N_NODES_STORAGE];   /* lumped: 1 above the cavitation floor, 0 on it */
    double Q[CIRCUIT_N_NODES_STORAGE], V[CIRCUIT_N_NODES_STORAGE], C[CIRCUIT_N_NODES_STORAGE];
    double beta[CIRCUIT_N_NODES_STORAGE];     /* beta with the hose share */
    double dbeta_dp[CIRCUIT_N_NODES_STORAGE]; /* partials of beta(p, V) */
    double dbeta_dV[CIRCUIT_N_NODES_STORAGE];
    double rate[CIRCUIT_N_NODES_STORAGE];     /* dp/dt of the lumped nodes */
    int held[CIRCUIT_N_NODES_STORAGE];        /* 1: rate clamped at 0 on the floor (its slope is 0) */
    double dx[CIRCUIT_N_X_STORAGE];           /* the rates at the point */
    double dp_dt[CIRCUIT_N_NODES_STORAGE];    /* the pressures' rates there: lumped (0 on the floor), roots' S f */
    ComponentJacobian comp[CIRCUIT_N_COMPONENTS_STORAGE];
    double lu[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE]; /* group g's J_ss at lu_start[g] */
    int lu_start[CIRCUIT_N_NODES_STORAGE + 1];
    int pivot[CIRCUIT_N_NODES_STORAGE];       /* group g's pivots at node_start[g] */
    int singular[CIRCUIT_N_NODES_STORAGE];    /* 1: J_ss singular (every path shut): sensitivity 0 */
} CircuitLinearization;

/* The linearisation at m's states and inputs; 0, or -1 if an algebraic group has no root. */
int circuit_linearize(const ModelData *m, CircuitLinearization *L);

/* The dense Jacobian J[i N_X + j] of the system in which every node pressure is an
 * independent state, at the linearisation L: a lumped node's row d(dp/dt)/dx, an
 * algebraic node's row d(sum Q)/dx of its flow balance (-1 on its own column where
 * its root is pinned on the cavitation floor), a component state's d(rate)/dx. One pass
 * over the components' partials; the reduced Jacobian of the rates (the algebraic
 * pressures eliminated, circuit_linearization_apply) is its Schur complement. */
void circuit_state_jacobian(const ModelData *m, const CircuitLinearization *L, double *J);

/* The directional derivative along (seed_x over the states, seed_u over the inputs,
 * both laid out as ModelData's x and in): d_dx of the rates (an algebraic slot: its
 * root's rate, see circuit_linearization_apply in circuit.c), d_y of the outputs and
 * node locals. */
void circuit_linearization_apply(const ModelData *m, const CircuitLinearization *L, const double *seed_x,
                                 const double *seed_u, double *d_dx, double *d_y);

/* The seeds of up to CIRCUIT_BLOCK_COLUMNS unit seeds in one pass over the circuit: column k
 * seeds state col_x[k] (an index into x) or, where col_x[k] < 0, input col_u[k]; each seed at
 * most once. Row r is the rate of state row_dx[r] or, where row_dx[r] < 0, output row_y[r]
 * (an index into y: a component's output or a node's local), out[r stride + k]; a row with
 * both < 0 is left as it is. The same
 * derivatives as circuit_linearization_apply with those seeds, for every column at once.
 * Returns 0, or -1 for a repeated seed, too many columns, an algebraic slot's rate among the
 * rows (its root's rate needs the laws' second derivatives: use apply) or a y entry that is
 * neither a component's output nor a node's local (the books'). */
#define CIRCUIT_BLOCK_COLUMNS 32 /* a block's seeds; its sensitivities stay on the stack */
int circuit_linearization_block(const ModelData *m, const CircuitLinearization *L, int n_cols, const int *col_x,
                                const int *col_u, int n_rows, const int *row_dx, const int *row_y, double *out,
                                int stride);

/* The dense Jacobian J[i n_known + k] = d unknown_i / d known_k by value references, as
 * model_directional_derivative (same return codes) with unit seeds: one linearisation
 * for all columns (circuit_model.c). */
int circuit_jacobian_matrix(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                            const unsigned int vr_known[], size_t n_known, double J[]);

/* circuit_jacobian_matrix by one pass over the circuit per CIRCUIT_BLOCK_COLUMNS knowns
 * (circuit_linearization_block) instead of one per known: the same Jacobian to rounding, and
 * the same return codes. An algebraic slot's rate among the unknowns (or a known repeated)
 * takes circuit_jacobian_matrix's way. */
int circuit_jacobian_assembled(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                               const unsigned int vr_known[], size_t n_known, double J[]);

/* Dense LU with partial pivoting in place (row-major n x n; 0 if singular) and its
 * solve of A z = b in place: the algebraic groups' J_ss and the Rosenbrock matrix. */
int circuit_lu_factor(int n, double *A, int *piv);
void circuit_lu_solve(int n, const double *A, const int *piv, double *b);

/* The band coordinates of the switching laws of the circuit at states x (node pressures
 * floored; algebraic slots as they are), in circuit order, of every component with a port on
 * an integrated (lumped) node of the plan; returns their number. */
int circuit_switch_values(const ModelData *m, const CircuitPlan *plan, const double *x, double *z);
#define CIRCUIT_N_SWITCHES_STORAGE (CIRCUIT_N_COMPONENTS_STORAGE * CIRCUIT_MAX_SWITCHES)

/* Upper bound of |lambda| [1/s] over the circuit's modes (lumped nodes and
 * component states), and a text naming the mode that sets it. */
double circuit_stiffest_eigenvalue(const ModelData *m, char *what, size_t what_len);

#endif
