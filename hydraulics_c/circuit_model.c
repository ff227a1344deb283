/* A circuit as an FMI model (fmu_build/c/model.h contract): checks, the initial
 * state, Model Exchange derivatives and the Co-Simulation doStep by RK4 sub-steps.
 *
 * doStep(h) from t_k: the inputs move inside the step as the master gives them at
 * t_k with the first time-derivatives it may send (fmi2SetRealInputDerivatives; 0
 * unless sent), tau = t - t_k: an input that is the integral of another (a
 * cylinder stroke of its rate, a motor angle of its speed) moves as
 *   x(t) = x_k + v_k tau + a tau^2 / 2   with its rate v(t) = v_k + a tau,
 * so chamber volumes and dV/dt stay consistent inside the step and friction sees
 * v(t); every other input (valve commands, pump speeds) moves as u_k + du tau.
 * With a = 0 a rate is held (first order in the macro step); with a sent as
 * (v_{k+1} - v_k)/H the motion is second order. The derivative sent for a stroke
 * itself is stored but not used: its rate input is the stroke rate by definition.
 * The step is n_sub equal RK4 sub-steps, as many as the cap solver.internalStep and
 * the stiffness bound ask for (the sub-step law in circuit.h): the step adapts to the
 * circuit, stable by the bound, and ends are computed as t + k h / n_sub, not
 * accumulated. After each sub-step the pressures are clamped to the cavitation floor
 * and component states to their ranges; a non-finite state is an error, never
 * returned. A step needing more than CIRCUIT_MAX_SUBSTEPS sub-steps is refused,
 * naming h, lambda and the parameters to change.
 *
 * With solver.method = rosenbrock the step is instead a sequence of linearly implicit
 * RODAS3 sub-steps on the analytic Jacobian, their lengths chosen by the embedded error
 * estimate (the end of this file): stable whatever the stiffness, so the stiffness bound
 * is not evaluated at all.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "model.h"
#include "rodas3.h"

#define FAIL(...) do { snprintf(msg, msg_len, __VA_ARGS__); return 1; } while (0)

static int is_choice(double value, int low, int high) {
    return value == floor(value) && value >= low && value <= high;
}

static int check_globals(const ModelData *m, char *msg, size_t msg_len) {
    const OilParams *oil = &m->g.oil;
    if (!is_choice(oil->model, 0, OIL_N_MODELS - 1))
        FAIL("oil.model = %g must be 0 (constant), 1 (Merritt), 2 (polytropic air) or 3 (air + dissolution)", oil->model);
    if (!(oil->air_fraction >= 0.0 && oil->air_fraction < 1.0))
        FAIL("oil.airFraction = %g must be in [0, 1)", oil->air_fraction);
    if (lround(oil->model) == OIL_MODEL_AIR_DISSOLUTION
        && !(oil->critical_pressure - OIL_ATMOSPHERIC_PRESSURE > 2.0 * oil->dissolution_width))
        FAIL("oil.criticalPressure = %g Pa must exceed atmospheric %g Pa by more than twice "
             "oil.dissolutionWidth = %g Pa", oil->critical_pressure, OIL_ATMOSPHERIC_PRESSURE,
             oil->dissolution_width);
    if (!(oil->viscosity100 < oil->viscosity40))
        FAIL("oil.viscosity100 = %g m2/s must be below oil.viscosity40 = %g m2/s: an oil thins as it warms "
             "(the Walther law needs it)", oil->viscosity100, oil->viscosity40);
    if (!(oil->cavitation_pressure < m->g.tank_pressure))
        FAIL("oil.cavitationPressure = %g Pa must be below tank.p = %g Pa",
             oil->cavitation_pressure, m->g.tank_pressure);
    if (!(m->g.internal_step > 0.0))
        FAIL("solver.internalStep = %g s must be > 0", m->g.internal_step);
    if (!(m->g.stability_safety > 0.0 && m->g.stability_safety <= 1.0))
        FAIL("solver.stabilitySafety = %g must be in (0, 1]: the fraction of RK4's stability limit "
             "a sub-step may use", m->g.stability_safety);
    if (!is_choice(m->g.method, SOLVER_RK4, SOLVER_ROSENBROCK))
        FAIL("solver.method = %g must be 0 (rk4) or 1 (rosenbrock)", m->g.method);
    if (!(m->g.rtol >= 1e-12 && m->g.rtol <= 0.1))
        FAIL("solver.rtol = %g must be in [1e-12, 0.1]", m->g.rtol);
    if (!(m->g.atol >= 1e-12 && m->g.atol <= 0.1))
        FAIL("solver.atol = %g must be in [1e-12, 0.1] (a fraction of each state's nominal value)", m->g.atol);
    return 0;
}

static int check_nodes_and_components(const ModelData *m, char *msg, size_t msg_len) {
    const double fl = m->g.oil.cavitation_pressure;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        const CircuitNode *node = &circuit_nodes[n];
        if (!is_choice(m->par[node->method], 0, 1))
            FAIL("method of the node of %s = %g must be 0 (lumped) or 1 (singular perturbation)",
                 node->pressure_name, m->par[node->method]);
        if (node->p0 != CIRCUIT_NONE && !(m->par[node->p0] >= fl))
            FAIL("%s = %g Pa (initial %s) is below the cavitation floor oil.cavitationPressure = %g Pa",
                 node->p0_name, m->par[node->p0], node->pressure_name, fl);
    }
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        if (!cc->type->check) continue;
        ComponentIO io;
        memset(&io, 0, sizeof io);
        io.par = m->par + cc->par;
        io.u = m->in + cc->u;
        io.g = &m->g;
        if (cc->type->check(&io, cc->par_names, cc->in_names, msg, msg_len)) return 1;
    }
    for (int k = 0; k < CIRCUIT_N_CONSTRAINTS; k++) {
        const CircuitConstraint *r = &circuit_constraints[k];
        const double a = m->par[r->a], b = m->par[r->b];
        if (r->strict ? !(a > b) : !(a >= b))
            FAIL("%s = %g must be %s %s = %g (%s)", r->a_name, a, r->strict ? ">" : ">=", r->b_name, b, r->reason);
    }
    return 0;
}

static int check_inputs(const ModelData *m, char *msg, size_t msg_len) {
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        for (int i = 0; i < cc->type->n_inputs; i++) {
            if (!isfinite(m->in[cc->u + i]))
                FAIL("input %s = %g is not a finite number", cc->in_names[i], m->in[cc->u + i]);
            if (!isfinite(m->in_der[cc->u + i]))
                FAIL("input d(%s)/dt = %g is not a finite number", cc->in_names[i], m->in_der[cc->u + i]);
        }
    }
    return 0;
}

static const char *state_name(int i) {
    if (i < CIRCUIT_N_NODES) return circuit_nodes[i].pressure_name;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        if (i >= cc->x && i < cc->x + cc->type->n_states) return cc->state_names[i - cc->x];
    }
    return "?";
}

static int check_states(const ModelData *m, char *msg, size_t msg_len) {
    for (int i = 0; i < CIRCUIT_N_X; i++)
        if (!isfinite(m->x[i])) FAIL("state %s = %g is not a finite number", state_name(i), m->x[i]);
    return 0;
}

/* Finite states can still give non-finite rates or outputs (e.g. a spool state of
 * 1e308 divided by its time constant): report it instead of handing it out. */
static int check_results(const ModelData *m, char *msg, size_t msg_len) {
    for (int i = 0; i < CIRCUIT_N_X; i++)
        if (!isfinite(m->dx[i])) FAIL("der(%s) = %g is not finite for the given states", state_name(i), m->dx[i]);
    for (int i = 0; i < CIRCUIT_N_Y; i++)
        if (!isfinite(m->y[i])) FAIL("an output (%s) is not finite for the given states and inputs",
                                     circuit_output_names[i]);
    return 0;
}

static void list_algebraic_failure(const ModelData *m, char *msg, size_t msg_len) {
    snprintf(msg, msg_len, "the flow balance of an algebraic (singular_perturbation) node has no root between "
             "oil.cavitationPressure and the highest pressure around it, or its solve ran out of iterations (nodes:");
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        if (lround(m->par[circuit_nodes[n].method]) != NODE_SINGULAR_PERTURBATION) continue;
        const size_t used = strlen(msg);
        snprintf(msg + used, msg_len - used, " %s", circuit_nodes[n].pressure_name);
    }
    const size_t used = strlen(msg);
    snprintf(msg + used, msg_len - used, ")");
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    if (check_globals(m, msg, msg_len) || check_nodes_and_components(m, msg, msg_len) ||
        check_inputs(m, msg, msg_len))
        return 1;
    m->g.next_substep = 0.0; /* no Rosenbrock proposal yet */
    for (int i = BAL_IN; i < BAL_HELD; i++) m->y[CIRCUIT_Y_BALANCE + i] = 0.0; /* the oil balance starts here */
    for (int i = 0; i < CIRCUIT_ENERGY_N_RATES; i++) m->y[CIRCUIT_Y_ENERGY + CIRCUIT_ENERGY_N_RATES + i] = 0.0;
    m->y[CIRCUIT_Y_BALANCE + BAL_KEPT] = 1.0;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        for (int i = 0; i < cc->type->n_states; i++) m->x[cc->x + i] = cc->type->state_start[i];
    }
    /* Nodes with an initial pressure start at it; the others (e.g. a supply gallery)
     * start at their flow balance with those, in either method, so a lumped node
     * begins without an artificial fast transient. */
    int balance[CIRCUIT_N_NODES_STORAGE], any = 0;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) {
        const CircuitNode *node = &circuit_nodes[n];
        balance[n] = node->p0 == CIRCUIT_NONE;
        any |= balance[n];
        m->x[n] = balance[n] ? m->g.tank_pressure : m->par[node->p0];
    }
    if (any && circuit_initial_balance(m, balance) != 0) {
        list_algebraic_failure(m, msg, msg_len);
        return 1;
    }
    return model_derivatives(m, t, msg, msg_len);
}

/* Rates and outputs at the stored states and inputs, checked, in a circuit_evaluate mode. */
static int derivatives_in_mode(ModelData *m, int mode, char *msg, size_t msg_len) {
    if (check_inputs(m, msg, msg_len) || check_states(m, msg, msg_len)) return 1;
    if (circuit_evaluate(m, NULL, m->in, m->x, m->dx, m->y, mode | CIRCUIT_OUTPUTS) != 0) {
        list_algebraic_failure(m, msg, msg_len);
        return 1;
    }
    return check_results(m, msg, msg_len);
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    return derivatives_in_mode(m, CIRCUIT_EXCHANGE, msg, msg_len);
}

/* model_derivatives for an integrator that keeps the algebraic nodes' slots as the
 * solver's warm starts only (the monolithic coupling): the slots get the root written
 * into ModelData and a zero rate, as in a Co-Simulation stage, so an implicit
 * integrator's Newton sees no rate there at all. */
int circuit_integrated_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    return derivatives_in_mode(m, CIRCUIT_STAGE, msg, msg_len);
}

/* The inputs tau after the step start (see the top of this file). */
static void inputs_at(const ModelData *m, double tau, double *u) {
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        for (int i = 0; i < cc->type->n_inputs; i++) {
            const int k = cc->u + i, rate = cc->type->integral_of[i];
            if (rate >= 0) {
                const int v = cc->u + rate;
                u[k] = m->in[k] + (m->in[v] + 0.5 * m->in_der[v] * tau) * tau;
            } else {
                u[k] = m->in[k] + m->in_der[k] * tau;
            }
        }
    }
}

static void clamp_states(const ModelData *m, double *x) {
    const double fl = m->g.oil.cavitation_pressure;
    for (int n = 0; n < CIRCUIT_N_NODES; n++) if (x[n] < fl) x[n] = fl;
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        for (int i = 0; i < cc->type->n_states; i++) {
            double *s = &x[cc->x + i];
            if (*s > cc->type->state_max[i]) *s = cc->type->state_max[i];
            else if (*s < cc->type->state_min[i]) *s = cc->type->state_min[i];
        }
    }
}

/* Copies the algebraic nodes' slots from one state vector to another. */
static void carry_roots(const CircuitPlan *plan, const double *from, double *to) {
    for (int n = 0; n < CIRCUIT_N_NODES; n++) if (plan->algebraic[n]) to[n] = from[n];
}

static int stage(ModelData *m, const CircuitPlan *plan, double tau, double *x, double *dx, double *y, int mode) {
    double u[CIRCUIT_N_IN_STORAGE];
    inputs_at(m, tau, u);
    return circuit_evaluate(m, plan, u, x, dx, y, mode);
}

/* The stiffness bound over a step: the larger of its values at the start and the end
 * inputs (circuit.h, the sub-step law); *at_end tells which. */
static double step_stiffness(ModelData *m, double h, int *at_end) {
    double start_in[CIRCUIT_N_IN_STORAGE], end_in[CIRCUIT_N_IN_STORAGE];
    const double at_start = circuit_stiffest_eigenvalue(m, NULL, 0);
    inputs_at(m, h, end_in);
    memcpy(start_in, m->in, sizeof start_in);
    memcpy(m->in, end_in, sizeof end_in);
    const double at_stop = circuit_stiffest_eigenvalue(m, NULL, 0);
    memcpy(m->in, start_in, sizeof start_in);
    *at_end = at_stop > at_start;
    return *at_end ? at_stop : at_start;
}

/* The text naming the mode that sets the bound, at the end of the step that sets it. */
static void stiffest_mode(ModelData *m, double h, int at_end, char *what, size_t what_len) {
    double start_in[CIRCUIT_N_IN_STORAGE], end_in[CIRCUIT_N_IN_STORAGE];
    inputs_at(m, at_end ? h : 0.0, end_in);
    memcpy(start_in, m->in, sizeof start_in);
    memcpy(m->in, end_in, sizeof end_in);
    circuit_stiffest_eigenvalue(m, what, what_len);
    memcpy(m->in, start_in, sizeof start_in);
}

/* ---- switching laws as events ---------------------------------------------------
 * A component's switching law changes over a narrow band of its port pressures (a valve's
 * opening, the accumulator's bladder closure), far narrower than a sub-step's pressure change
 * can be. Its band coordinate z (circuit.h, ComponentSwitches) is 0 and 1 at the band's edges,
 * where the law's curvature jumps. A sub-step that would end more than SWITCH_LANDING past an
 * edge it crossed is cut at the secant estimate of the crossing (just past it), and one that
 * starts in a band moves at most SWITCH_BAND_STEP across it: the RK4 stages then never straddle
 * an edge by more than a sliver, and they resolve the law inside the band (docs/theory.md). */
#define SWITCH_LANDING 0.005  /* band coordinates a sub-step may end past an edge it crossed */
#define SWITCH_BAND_STEP 0.1 /* the longest move across a band in one sub-step */
#define SWITCH_MAX_CUTS 40    /* tries to place one sub-step's end */
#define SWITCH_BUDGET 4000    /* cut sub-steps one doStep may add: an importer never hangs */

/* The fraction of a sub-step, from band coordinates z0 to z1, that the switching laws allow. */
static double switch_fraction(int n, const double *z0, const double *z1) {
    double theta = 1.0;
    for (int i = 0; i < n; i++) {
        const double a = z0[i], d = z1[i] - a, move = fabs(d);
        if (!(move > 0.0)) continue; /* also NaN: the step's own check reports it */
        for (int e = 0; e <= 1; e++) {
            const double ahead = d > 0.0 ? e - a : a - e; /* the edge lies ahead of the start */
            if (ahead > 0.0 && move - ahead > SWITCH_LANDING) {
                const double f = (ahead + 0.5 * SWITCH_LANDING) / move;
                if (f < theta) theta = f;
            }
        }
        if (a > -SWITCH_LANDING && a < 1.0 + SWITCH_LANDING && move > SWITCH_BAND_STEP) {
            const double f = 0.8 * SWITCH_BAND_STEP / move; /* aimed inside the limit: one cut, not a creep */
            if (f < theta) theta = f;
        }
    }
    return theta;
}

/* One classical RK4 sub-step from x over [tau, tau + dt] into out; nonzero if an algebraic
 * solve failed. An algebraic node's slot carries the latest root into the next stage: it is
 * only the solver's warm start (rate 0), and the root moves little from stage to stage. */
/* The books' rates of the stage just evaluated, times its weight, into acc: the oil balance's
 * first, then the energy books' (circuit.h). */
#define BOOKS_N_RATES (BAL_IN - BAL_RATE_IN + CIRCUIT_ENERGY_N_RATES)
static void balance_rates(const ModelData *m, double w, double *acc) {
    const double *r = m->y + CIRCUIT_Y_BALANCE, *e = m->y + CIRCUIT_Y_ENERGY;
    for (int i = 0; i < BAL_IN - BAL_RATE_IN; i++) acc[i] += w * r[BAL_RATE_IN + i];
    acc += BAL_IN - BAL_RATE_IN;
    for (int i = 0; i < CIRCUIT_ENERGY_N_RATES; i++) acc[i] += w * e[i];
}

static int rk4_substep(ModelData *m, const CircuitPlan *plan, const double *x, double tau, double dt, double *out,
                       double *bal) {
    double k1[CIRCUIT_N_X_STORAGE], k2[CIRCUIT_N_X_STORAGE], k3[CIRCUIT_N_X_STORAGE], k4[CIRCUIT_N_X_STORAGE],
           tmp[CIRCUIT_N_X_STORAGE], warm[CIRCUIT_N_X_STORAGE], x0[CIRCUIT_N_X_STORAGE];
    int failed = 0;
    memcpy(x0, x, sizeof x0);
    for (int i = 0; i < BOOKS_N_RATES; i++) bal[i] = 0.0;
    failed |= stage(m, plan, tau, x0, k1, m->y, CIRCUIT_STAGE) != 0;
    balance_rates(m, dt / 6.0, bal);
    for (int i = 0; i < CIRCUIT_N_X; i++) tmp[i] = x0[i] + 0.5 * dt * k1[i];
    carry_roots(plan, x0, tmp);
    failed |= stage(m, plan, tau + 0.5 * dt, tmp, k2, m->y, CIRCUIT_STAGE) != 0;
    balance_rates(m, dt / 3.0, bal);
    carry_roots(plan, tmp, warm);
    for (int i = 0; i < CIRCUIT_N_X; i++) tmp[i] = x0[i] + 0.5 * dt * k2[i];
    carry_roots(plan, warm, tmp);
    failed |= stage(m, plan, tau + 0.5 * dt, tmp, k3, m->y, CIRCUIT_STAGE) != 0;
    balance_rates(m, dt / 3.0, bal);
    carry_roots(plan, tmp, warm);
    for (int i = 0; i < CIRCUIT_N_X; i++) tmp[i] = x0[i] + dt * k3[i];
    carry_roots(plan, warm, tmp);
    failed |= stage(m, plan, tau + dt, tmp, k4, m->y, CIRCUIT_STAGE) != 0;
    balance_rates(m, dt / 6.0, bal);
    carry_roots(plan, tmp, warm);
    for (int i = 0; i < CIRCUIT_N_X; i++) out[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    carry_roots(plan, warm, out); /* the root at tau + dt: the next stage 1 solves from it */
    return failed;
}

static int rosenbrock_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len);

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    if (!(h > 0.0) || !isfinite(h)) FAIL("communication step h = %g s must be > 0 and finite", h);
    if (check_inputs(m, msg, msg_len) || check_states(m, msg, msg_len)) return 1;
    if (m->g.method > 0.5) return rosenbrock_do_step(m, t, h, msg, msg_len); /* SOLVER_ROSENBROCK, checked */
    const double cap = m->g.internal_step, safety = m->g.stability_safety;
    int at_end;
    const double lambda = step_stiffness(m, h, &at_end);
    const double by_cap = h / cap;                                       /* sub-steps the cap asks for */
    const double by_bound = h * lambda / (safety * RK4_STABILITY_LIMIT); /* ... and the stability bound */
    if (!(by_cap <= CIRCUIT_MAX_SUBSTEPS && by_bound <= CIRCUIT_MAX_SUBSTEPS)) {
        if (!(by_bound > by_cap))
            FAIL("communication step h = %g s would take %.3g RK4 sub-steps of solver.internalStep = %g s "
                 "(allowed: at most %d per doStep; |lambda| <= %.3g 1/s at solver.stabilitySafety = %g asks "
                 "for %.3g); use a shorter communication step or a larger solver.internalStep",
                 h, by_cap, cap, CIRCUIT_MAX_SUBSTEPS, lambda, safety, by_bound);
        char what[400];
        stiffest_mode(m, h, at_end, what, sizeof what);
        FAIL("communication step h = %g s would take %.3g RK4 sub-steps of %.3g s = solver.stabilitySafety %g "
             "x %.2f/|lambda| (at most %d allowed per doStep: use a shorter step); |lambda| <= %.3g 1/s of %s",
             h, by_bound, safety * RK4_STABILITY_LIMIT / lambda, safety, RK4_STABILITY_LIMIT,
             CIRCUIT_MAX_SUBSTEPS, lambda, what);
    }
    /* a cap that divides h gives exactly h / cap sub-steps: a remainder of 1e-9 of one is rounding */
    long n_steps = (long)ceil(by_cap - 1e-9);
    if ((long)ceil(by_bound) > n_steps) n_steps = (long)ceil(by_bound);
    if (n_steps < 1) n_steps = 1;

    double x[CIRCUIT_N_X_STORAGE], tmp[CIRCUIT_N_X_STORAGE];
    double z0[CIRCUIT_N_SWITCHES_STORAGE], z1[CIRCUIT_N_SWITCHES_STORAGE];
    double bal[BOOKS_N_RATES], *volumes = m->y + CIRCUIT_Y_BALANCE + BAL_IN; /* the oil balance's */
    double *energies = m->y + CIRCUIT_Y_ENERGY + CIRCUIT_ENERGY_N_RATES;  /* the energy books' */
    CircuitPlan plan; /* the node methods do not change inside a step */
    int failed = 0;
    long budget = SWITCH_BUDGET;
    circuit_plan(m, NULL, &plan);
    memcpy(x, m->x, sizeof x);
    const int n_switches = circuit_switch_values(m, &plan, x, z0);

    for (long k = 0; k < n_steps; k++) {
        double tau = h * (double)k / (double)n_steps;
        const double t1 = (k + 1 == n_steps) ? h : h * (double)(k + 1) / (double)n_steps;
        while (tau < t1) {
            /* the sub-step to the grid point t1, cut where a switching law's band edge lies
             * inside it (located as an event) or where it would cross a band too fast */
            double dt = t1 - tau;
            int sub_failed;
            for (int tries = 0;; tries++) {
                sub_failed = rk4_substep(m, &plan, x, tau, dt, tmp, bal);
                if (n_switches == 0 || budget <= 0 || tries == SWITCH_MAX_CUTS) break;
                circuit_switch_values(m, &plan, tmp, z1);
                const double theta = switch_fraction(n_switches, z0, z1);
                if (!(theta < 1.0)) break;
                budget--;
                dt *= fmin(theta, 0.95); /* a curved z(t) must not make the cuts creep */
            }
            for (int i = 0; i < CIRCUIT_N_X; i++) {
                if (!isfinite(tmp[i])) {
                    memcpy(m->x, x, sizeof x);
                    FAIL("a state (%s) became non-finite in the step from t = %g s (h = %g s)", state_name(i), t,
                         h);
                }
            }
            failed |= sub_failed;
            for (int i = 0; i < BAL_IN - BAL_RATE_IN; i++) volumes[i] += bal[i];
            for (int i = 0; i < CIRCUIT_ENERGY_N_RATES; i++) energies[i] += bal[BAL_IN - BAL_RATE_IN + i];
            clamp_states(m, tmp);
            memcpy(x, tmp, sizeof x);
            tau = (dt == t1 - tau) ? t1 : tau + dt;
            if (n_switches) circuit_switch_values(m, &plan, x, z0);
        }
    }
    /* rates and outputs at the end of the step (also the algebraic roots) */
    failed |= stage(m, &plan, h, x, m->dx, m->y, CIRCUIT_STAGE | CIRCUIT_OUTPUTS) != 0;
    memcpy(m->x, x, sizeof x);
    if (failed) {
        list_algebraic_failure(m, msg, msg_len);
        return 1;
    }
    return check_results(m, msg, msg_len);
}

/* ---- directional derivatives (model.h) ----------------------------------------- */

/* Where a ModelData offset lies: *index set to its position in that array. */
enum { FIELD_OTHER, FIELD_X, FIELD_DX, FIELD_IN, FIELD_Y };

static int field_of(size_t offset, int *index) {
    static const struct { size_t start, count; int kind; } arrays[] = {
        { offsetof(ModelData, x), CIRCUIT_N_X, FIELD_X },
        { offsetof(ModelData, dx), CIRCUIT_N_X, FIELD_DX },
        { offsetof(ModelData, in), CIRCUIT_N_IN, FIELD_IN },
        { offsetof(ModelData, y), CIRCUIT_N_Y, FIELD_Y },
    };
    for (size_t a = 0; a < sizeof arrays / sizeof arrays[0]; a++) {
        if (offset >= arrays[a].start && offset < arrays[a].start + arrays[a].count * sizeof(double)) {
            *index = (int)((offset - arrays[a].start) / sizeof(double));
            return arrays[a].kind;
        }
    }
    *index = -1;
    return FIELD_OTHER;
}

/* 0, or the model.h code of the first bad value reference. */
static int check_references(const unsigned int vr_unknown[], size_t n_unknown, const unsigned int vr_known[],
                            size_t n_known) {
    int index;
    for (size_t k = 0; k < n_known; k++) {
        if (vr_known[k] >= MODEL_N_VARIABLES) return MODEL_DD_BAD_REFERENCE;
        const int kind = field_of(model_variables[vr_known[k]].offset, &index);
        if (kind != FIELD_X && kind != FIELD_IN) return MODEL_DD_BAD_KNOWN;
    }
    for (size_t k = 0; k < n_unknown; k++)
        if (vr_unknown[k] >= MODEL_N_VARIABLES) return MODEL_DD_BAD_REFERENCE;
    return 0;
}

/* Where an unknown's value lies in the applied linearisation (field_of). */
typedef struct { int kind, index; } Slot;

static Slot slot_of(unsigned int vr) {
    Slot s;
    s.kind = field_of(model_variables[vr].offset, &s.index);
    return s;
}

static double slot_value(Slot s, const double *sx, const double *su, const double *d_dx, const double *d_y) {
    switch (s.kind) {
    case FIELD_X: return sx[s.index];
    case FIELD_DX: return d_dx[s.index];
    case FIELD_IN: return su[s.index];
    case FIELD_Y: return d_y[s.index];
    default: return 0.0; /* a parameter */
    }
}

/* The unknowns' seeds out of the applied linearisation, out[k stride]; the first
 * n_slots unknowns by their resolved slots, the rest looked up; 1 if one is not finite. */
static int gather(const unsigned int vr_unknown[], size_t n_unknown, const Slot *slots, size_t n_slots,
                  const double *sx, const double *su, const double *d_dx, const double *d_y, double *out,
                  size_t stride) {
    for (size_t k = 0; k < n_unknown; k++) {
        const double s = slot_value(k < n_slots ? slots[k] : slot_of(vr_unknown[k]), sx, su, d_dx, d_y);
        if (!isfinite(s)) return 1;
        out[k * stride] = s;
    }
    return 0;
}

/* Adds seed to the state or input slot of a known (checked by check_references). */
static void add_seed(unsigned int vr, double seed, double *sx, double *su) {
    int index;
    if (field_of(model_variables[vr].offset, &index) == FIELD_X) sx[index] += seed;
    else su[index] += seed;
}

static int linearize_checked(ModelData *m, CircuitLinearization *L) {
    char msg[256];
    if (check_inputs(m, msg, sizeof msg) || check_states(m, msg, sizeof msg)) return 1;
    return circuit_linearize(m, L) != 0;
}

/* The linearisation at m (circuit_linearize) and J seed by circuit_linearization_apply,
 * one pass over the circuit for the whole seed. */
int model_directional_derivative(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                                 const unsigned int vr_known[], size_t n_known,
                                 const double seed[], double sensitivity[]) {
    double sx[CIRCUIT_N_X_STORAGE], su[CIRCUIT_N_IN_STORAGE], d_dx[CIRCUIT_N_X_STORAGE], d_y[CIRCUIT_N_Y_STORAGE];
    const int bad = check_references(vr_unknown, n_unknown, vr_known, n_known);
    if (bad) return bad;
    CircuitLinearization L;
    if (linearize_checked(m, &L)) return 1;
    memset(sx, 0, sizeof sx);
    memset(su, 0, sizeof su);
    memset(d_y, 0, sizeof d_y); /* the books' locals (oil balance, energy) have no partials here: 0 */
    for (size_t k = 0; k < n_known; k++) add_seed(vr_known[k], seed[k], sx, su);
    circuit_linearization_apply(m, &L, sx, su, d_dx, d_y);
    return gather(vr_unknown, n_unknown, NULL, 0, sx, su, d_dx, d_y, sensitivity, 1);
}

/* One linearisation, then one pass per known (a unit seed each) over the components
 * that seed reaches (circuit_linearization_apply skips the rest). */
int circuit_jacobian_matrix(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                            const unsigned int vr_known[], size_t n_known, double J[]) {
    double sx[CIRCUIT_N_X_STORAGE], su[CIRCUIT_N_IN_STORAGE], d_dx[CIRCUIT_N_X_STORAGE], d_y[CIRCUIT_N_Y_STORAGE];
    const int bad = check_references(vr_unknown, n_unknown, vr_known, n_known);
    if (bad) return bad;
    CircuitLinearization L;
    if (linearize_checked(m, &L)) return 1;
    Slot slots[MODEL_N_VARIABLES]; /* resolved once for all columns; beyond (repeats): looked up */
    const size_t n_slots = n_unknown < MODEL_N_VARIABLES ? n_unknown : MODEL_N_VARIABLES;
    for (size_t k = 0; k < n_slots; k++) slots[k] = slot_of(vr_unknown[k]);
    memset(sx, 0, sizeof sx);
    memset(su, 0, sizeof su);
    memset(d_y, 0, sizeof d_y); /* the books' locals have no partials here: 0 (apply writes the rest) */
    for (size_t k = 0; k < n_known; k++) {
        add_seed(vr_known[k], 1.0, sx, su);
        circuit_linearization_apply(m, &L, sx, su, d_dx, d_y);
        const int bad_value = gather(vr_unknown, n_unknown, slots, n_slots, sx, su, d_dx, d_y, J + k, n_known);
        add_seed(vr_known[k], -1.0, sx, su); /* back to exactly 0 */
        if (bad_value) return 1;
    }
    return 0;
}

/* The unknowns as rows of circuit_linearization_block: a rate or an output, else neither (a
 * state or input: its own seed; a parameter: 0; written by the caller); 1 where the block
 * cannot give one (an algebraic slot's rate; a books' local is refused by the block itself). */
static int block_rows(const CircuitLinearization *L, const unsigned int vr_unknown[], size_t n_unknown, int *row_dx,
                      int *row_y) {
    for (size_t r = 0; r < n_unknown; r++) {
        const Slot s = slot_of(vr_unknown[r]);
        if (s.kind == FIELD_DX && s.index < CIRCUIT_N_NODES && L->plan.algebraic[s.index]) return 1;
        row_dx[r] = s.kind == FIELD_DX ? s.index : -1;
        row_y[r] = s.kind == FIELD_Y ? s.index : -1;
    }
    return 0;
}

/* 1 if a known repeats (the block seeds each at most once). */
static int repeated_known(const unsigned int vr_known[], size_t n_known) {
    for (size_t a = 0; a < n_known; a++)
        for (size_t b = a + 1; b < n_known; b++) if (vr_known[a] == vr_known[b]) return 1;
    return 0;
}

/* circuit.h. One linearisation, then circuit_linearization_block over the knowns in blocks;
 * where the block cannot serve (an algebraic slot's rate asked, a known repeated, more
 * unknowns or knowns than variables), circuit_jacobian_matrix. */
int circuit_jacobian_assembled(ModelData *m, const unsigned int vr_unknown[], size_t n_unknown,
                               const unsigned int vr_known[], size_t n_known, double J[]) {
    int row_dx[MODEL_N_VARIABLES], row_y[MODEL_N_VARIABLES];
    const int bad = check_references(vr_unknown, n_unknown, vr_known, n_known);
    if (bad) return bad;
    if (n_unknown > MODEL_N_VARIABLES || n_known > MODEL_N_VARIABLES || repeated_known(vr_known, n_known))
        return circuit_jacobian_matrix(m, vr_unknown, n_unknown, vr_known, n_known, J);
    CircuitLinearization L;
    if (linearize_checked(m, &L)) return 1;
    if (block_rows(&L, vr_unknown, n_unknown, row_dx, row_y))
        return circuit_jacobian_matrix(m, vr_unknown, n_unknown, vr_known, n_known, J);
    for (size_t k0 = 0; k0 < n_known; k0 += CIRCUIT_BLOCK_COLUMNS) {
        const int n_cols = (int)(n_known - k0 < CIRCUIT_BLOCK_COLUMNS ? n_known - k0 : CIRCUIT_BLOCK_COLUMNS);
        int col_x[CIRCUIT_BLOCK_COLUMNS], col_u[CIRCUIT_BLOCK_COLUMNS];
        for (int k = 0; k < n_cols; k++) {
            int index;
            const int kind = field_of(model_variables[vr_known[k0 + k]].offset, &index);
            col_x[k] = kind == FIELD_X ? index : -1;
            col_u[k] = kind == FIELD_X ? -1 : index;
        }
        if (circuit_linearization_block(m, &L, n_cols, col_x, col_u, (int)n_unknown, row_dx, row_y, J + k0,
                                        (int)n_known))
            return circuit_jacobian_matrix(m, vr_unknown, n_unknown, vr_known, n_known, J);
        for (size_t r = 0; r < n_unknown; r++) {
            double *out = J + r * n_known + k0;
            if (row_dx[r] >= 0 || row_y[r] >= 0) {
                for (int k = 0; k < n_cols; k++)
                    if (!isfinite(out[k])) return 1;
                continue;
            }
            const Slot own = slot_of(vr_unknown[r]); /* a state's or input's own seed; a parameter's 0 */
            for (int k = 0; k < n_cols; k++) {
                const int kind = col_x[k] >= 0 ? FIELD_X : FIELD_IN, index = col_x[k] >= 0 ? col_x[k] : col_u[k];
                out[k] = own.kind == kind && own.index == index ? 1.0 : 0.0;
            }
        }
    }
    return 0;
}

/* ---- the Rosenbrock doStep (solver.method = rosenbrock) -------------------------
 *
 * RODAS3 (rodas3.h: its table, source and increment form) over sub-steps dt from tau, J the
 * Jacobian df/dx of the states at (tau, x) and f_tau = df/dtau there.
 * The states integrated are the lumped pressures and the component states; an algebraic
 * (singular-perturbation) node is solved at every stage by its Newton, as in RK4, warm
 * started from its linear prediction, and J is the reduced system's, the roots
 * eliminated from the full Jacobian by the implicit function theorem (reduce_jacobian).
 * Error control: the root mean square of
 * e_i / (atol nominal_i + rtol max(|x_i|, |x_new_i|)) must be <= 1; the next sub-step is
 * dt min(6, max(0.2, 0.9 err^(-1/3))) (no growth right after a rejection), at most
 * solver.internalStep, and the proposal is carried into the next doStep. */
/* Sub-step attempts (accepted or rejected) one doStep may make before it is refused. */
#define ROSENBROCK_MAX_SUBSTEPS 10000

/* The integrated states (not an algebraic slot) and each one's absolute tolerance, and
 * the algebraic slots. */
typedef struct {
    int n, n_roots;
    int idx[CIRCUIT_N_X_STORAGE];
    int roots[CIRCUIT_N_NODES_STORAGE];
    double atol[CIRCUIT_N_X_STORAGE]; /* by position in x */
} RosenbrockSet;

static void rosenbrock_set(const ModelData *m, const CircuitPlan *plan, RosenbrockSet *S) {
    double nominal[CIRCUIT_N_X_STORAGE];
    for (int i = 0; i < CIRCUIT_N_X; i++) nominal[i] = 1.0;
#if MODEL_N_STATES > 0
    for (int k = 0; k < MODEL_N_STATES; k++) {
        int i;
        if (field_of(model_state_offsets[k], &i) == FIELD_X) nominal[i] = model_state_nominals[k];
    }
#endif
    S->n = S->n_roots = 0;
    for (int i = 0; i < CIRCUIT_N_X; i++) {
        S->atol[i] = m->g.atol * nominal[i];
        if (i < CIRCUIT_N_NODES && plan->algebraic[i]) S->roots[S->n_roots++] = i;
        else S->idx[S->n++] = i;
    }
}

/* The input rates du/dtau at tau (the motion of inputs_at). */
static void input_rates_at(const ModelData *m, double tau, double *du) {
    for (int c = 0; c < CIRCUIT_N_COMPONENTS; c++) {
        const CircuitComponent *cc = &circuit_components[c];
        for (int i = 0; i < cc->type->n_inputs; i++) {
            const int k = cc->u + i, rate = cc->type->integral_of[i];
            du[k] = rate >= 0 ? m->in[cc->u + rate] + m->in_der[cc->u + rate] * tau : m->in_der[k];
        }
    }
}

/* What a sub-step from (tau, x) needs of the point: f there (algebraic roots written into
 * x, their rates 0), f_tau, J over the integrated states (row-major n x n) and the roots'
 * sensitivities to them, dp_root = Sens dx (row-major n_roots x n). */
typedef struct {
    double f[CIRCUIT_N_X_STORAGE], f_tau[CIRCUIT_N_X_STORAGE];
    double J[CIRCUIT_N_X_STORAGE * CIRCUIT_N_X_STORAGE];
    double sens[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_X_STORAGE];
} RosenbrockPoint;

/* J of the reduced system from the full one (circuit_state_jacobian): with d the
 * integrated states and s the roots, whose flow balances hold, J_ss dp_s + J_sd dx_d = 0,
 * so dp_s = Sens dx_d, Sens = -J_ss^-1 J_sd, and J = J_dd + J_ds Sens (the Schur
 * complement; a singular J_ss, every path shut, gives Sens = 0 as in circuit.c). */
static void reduce_jacobian(const RosenbrockSet *S, const double *full, RosenbrockPoint *P) {
    const int N = CIRCUIT_N_X, n = S->n, ns = S->n_roots;
    double A[CIRCUIT_N_NODES_STORAGE * CIRCUIT_N_NODES_STORAGE], z[CIRCUIT_N_NODES_STORAGE];
    int piv[CIRCUIT_N_NODES_STORAGE];
    for (int a = 0; a < ns; a++)
        for (int b = 0; b < ns; b++) A[a * ns + b] = full[S->roots[a] * N + S->roots[b]];
    const int regular = ns > 0 && circuit_lu_factor(ns, A, piv);
    for (int c = 0; c < n; c++) {
        for (int a = 0; a < ns; a++) z[a] = regular ? full[S->roots[a] * N + S->idx[c]] : 0.0;
        if (regular) circuit_lu_solve(ns, A, piv, z);
        for (int a = 0; a < ns; a++) P->sens[a * n + c] = -z[a];
        for (int r = 0; r < n; r++) {
            double v = full[S->idx[r] * N + S->idx[c]];
            for (int a = 0; a < ns; a++) v -= full[S->idx[r] * N + S->roots[a]] * z[a];
            P->J[r * n + c] = v;
        }
    }
}

static int rosenbrock_point(ModelData *m, const CircuitPlan *plan, const RosenbrockSet *S, double tau, double *x,
                            RosenbrockPoint *P) {
    double keep_x[CIRCUIT_N_X_STORAGE], keep_in[CIRCUIT_N_IN_STORAGE], u[CIRCUIT_N_IN_STORAGE];
    double sx[CIRCUIT_N_X_STORAGE], su[CIRCUIT_N_IN_STORAGE], d_y[CIRCUIT_N_Y_STORAGE];
    double full[CIRCUIT_N_X_STORAGE * CIRCUIT_N_X_STORAGE];
    CircuitLinearization L;
    inputs_at(m, tau, u);
    memcpy(keep_x, m->x, sizeof keep_x);
    memcpy(keep_in, m->in, sizeof keep_in);
    memcpy(m->x, x, sizeof keep_x);
    memcpy(m->in, u, sizeof u);
    const int status = circuit_linearize(m, &L); /* reads the point from m */
    memcpy(m->in, keep_in, sizeof keep_in);
    input_rates_at(m, tau, su);
    memcpy(m->x, keep_x, sizeof keep_x);
    if (status != 0) return 1;
    for (int i = 0; i < CIRCUIT_N_X; i++) {
        const int root = i < CIRCUIT_N_NODES && plan->algebraic[i];
        if (root) x[i] = L.pn[i];
        P->f[i] = root ? 0.0 : L.dx[i];
        sx[i] = 0.0;
    }
    circuit_linearization_apply(m, &L, sx, su, P->f_tau, d_y); /* f_tau = df/du du/dtau */
    circuit_state_jacobian(m, &L, full);
    reduce_jacobian(S, full, P);
    return 0;
}

/* One RODAS3 sub-step of dt from (tau, x) into x_new; *err its scaled error estimate.
 * 1 if it cannot be made (G singular, a stage without algebraic roots, non-finite). */
static int rosenbrock_attempt(ModelData *m, const CircuitPlan *plan, const RosenbrockSet *S,
                              const RosenbrockPoint *P, double tau, double dt, const double *x, double *x_new,
                              double *err) {
    const int n = S->n;
    double G[CIRCUIT_N_X_STORAGE * CIRCUIT_N_X_STORAGE], k[ROS_STAGES][CIRCUIT_N_X_STORAGE];
    double F[CIRCUIT_N_X_STORAGE], Y[CIRCUIT_N_X_STORAGE];
    int piv[CIRCUIT_N_X_STORAGE];
    for (int i = 0; i < n * n; i++) G[i] = -P->J[i];
    for (int r = 0; r < n; r++) G[r * n + r] += 1.0 / (ros_gamma[0] * dt);
    if (!circuit_lu_factor(n, G, piv)) return 1;
    memcpy(Y, x, sizeof Y); /* the algebraic slots: each stage's roots */
    memcpy(F, P->f, sizeof F);
    for (int s = 0; s < ROS_STAGES; s++) {
        if (s > 0 && ros_new_f[s]) {
            double dY[CIRCUIT_N_X_STORAGE];
            for (int r = 0; r < n; r++) {
                double v = 0.0;
                for (int j = 0; j < s; j++) v += ros_a[s][j] * k[j][r];
                dY[r] = v;
                Y[S->idx[r]] = x[S->idx[r]] + v;
            }
            for (int a = 0; a < S->n_roots; a++) { /* the roots' warm start: their linear prediction */
                double v = x[S->roots[a]];
                for (int r = 0; r < n; r++) v += P->sens[a * n + r] * dY[r];
                Y[S->roots[a]] = v;
            }
            if (stage(m, plan, tau + ros_alpha[s] * dt, Y, F, m->y, CIRCUIT_STAGE) != 0) return 1;
        }
        for (int r = 0; r < n; r++) {
            double v = F[S->idx[r]] + dt * ros_gamma[s] * P->f_tau[S->idx[r]];
            for (int j = 0; j < s; j++) v += ros_c[s][j] / dt * k[j][r];
            k[s][r] = v;
        }
        circuit_lu_solve(n, G, piv, k[s]);
    }
    memcpy(x_new, Y, sizeof Y); /* the last stage's roots: the next solve's warm start */
    double sum = 0.0;
    for (int r = 0; r < n; r++) {
        const int i = S->idx[r];
        double v = x[i], e = 0.0;
        for (int s = 0; s < ROS_STAGES; s++) { v += ros_m[s] * k[s][r]; e += ros_e[s] * k[s][r]; }
        if (!isfinite(v) || !isfinite(e)) return 1;
        x_new[i] = v;
        const double scale = S->atol[i] + m->g.rtol * fmax(fabs(x[i]), fabs(v));
        sum += (e / scale) * (e / scale);
    }
    *err = n > 0 ? sqrt(sum / n) : 0.0;
    return 0;
}

/* The books' rates at (tau, x), from one evaluation of a copy of x (its roots solved from x's
 * warm start; x itself untouched, so the integration does not see the books). */
static int books_rates_at(ModelData *m, const CircuitPlan *plan, double tau, const double *x, double *rates) {
    double xc[CIRCUIT_N_X_STORAGE], dx[CIRCUIT_N_X_STORAGE];
    memcpy(xc, x, sizeof xc);
    for (int i = 0; i < BOOKS_N_RATES; i++) rates[i] = 0.0;
    const int failed = stage(m, plan, tau, xc, dx, m->y, CIRCUIT_STAGE) != 0;
    balance_rates(m, 1.0, rates);
    return failed;
}

static int rosenbrock_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    CircuitPlan plan;
    RosenbrockSet S;
    RosenbrockPoint P;
    double x[CIRCUIT_N_X_STORAGE], x_new[CIRCUIT_N_X_STORAGE];
    /* the books (oil balance, energy): RODAS3's stages are no quadrature of their rates, so each
     * accepted sub-step adds the trapezoid of the rates at its ends (second order: the residual
     * the summaries report is that quadrature's error against the states' own integration) */
    double rate_start[BOOKS_N_RATES], rate_end[BOOKS_N_RATES];
    double *volumes = m->y + CIRCUIT_Y_BALANCE + BAL_IN, *energies = m->y + CIRCUIT_Y_ENERGY + CIRCUIT_ENERGY_N_RATES;
    circuit_plan(m, NULL, &plan);
    rosenbrock_set(m, &plan, &S);
    memcpy(x, m->x, sizeof x);
    if (books_rates_at(m, &plan, 0.0, x, rate_start) != 0) {
        list_algebraic_failure(m, msg, msg_len);
        return 1;
    }
    const double cap = m->g.internal_step;
    double dt = m->g.next_substep > 0.0 ? m->g.next_substep : h, tau = 0.0, err = 0.0;
    int fresh = 0, rejected = 0, attempts = 0, evaluated_at_end = 0;
    while (tau < h) {
        if (dt > cap) dt = cap;
        const int last = dt >= (h - tau) * (1.0 - 1e-9);
        const double step = last ? h - tau : dt;
        if (++attempts > ROSENBROCK_MAX_SUBSTEPS || !(step > 1e-14 * h))
            FAIL("communication step h = %g s from t = %g s needs more than %d Rosenbrock sub-steps "
                 "(solver.method = 1) at solver.rtol = %g, solver.atol = %g: stopped %g s into it with a "
                 "sub-step of %g s; loosen solver.rtol or solver.atol, shorten the communication step, or "
                 "use solver.method = 0 (rk4)", h, t, ROSENBROCK_MAX_SUBSTEPS, m->g.rtol, m->g.atol, tau, step);
        if (!fresh) { /* the Jacobian of a new point; a rejected sub-step keeps it */
            if (rosenbrock_point(m, &plan, &S, tau, x, &P) != 0) {
                list_algebraic_failure(m, msg, msg_len);
                return 1;
            }
            fresh = 1;
        }
        const int bad = rosenbrock_attempt(m, &plan, &S, &P, tau, step, x, x_new, &err);
        if (bad || !(err <= 1.0)) { /* reject: shorter, by the estimate where there is one */
            dt = step * (bad ? 0.25 : fmax(0.2, 0.9 * pow(err, -ROS_ERROR_EXPONENT)));
            rejected = 1;
            continue;
        }
        double grow = err > 0.0 ? 0.9 * pow(err, -ROS_ERROR_EXPONENT) : 6.0;
        grow = fmin(rejected ? 1.0 : 6.0, fmax(0.2, grow));
        const double proposal = step * grow;
        dt = last ? fmax(proposal, dt) : proposal; /* a short last piece says nothing of the next step */
        tau = last ? h : tau + step;
        clamp_states(m, x_new);
        memcpy(x, x_new, sizeof x);
        fresh = rejected = 0;
        /* the books' rates at the sub-step's end; at the step's end that evaluation is also the
         * step's own (rates, outputs and the algebraic roots into x), made once */
        const int books_failed = last ? stage(m, &plan, h, x, m->dx, m->y, CIRCUIT_STAGE | CIRCUIT_OUTPUTS) != 0
                                      : books_rates_at(m, &plan, tau, x, rate_end) != 0;
        if (last && !books_failed) {
            evaluated_at_end = 1;
            for (int i = 0; i < BOOKS_N_RATES; i++) rate_end[i] = 0.0;
            balance_rates(m, 1.0, rate_end);
        }
        if (books_failed) {
            list_algebraic_failure(m, msg, msg_len);
            return 1;
        }
        for (int i = 0; i < BAL_IN - BAL_RATE_IN; i++) volumes[i] += 0.5 * step * (rate_start[i] + rate_end[i]);
        for (int i = 0; i < CIRCUIT_ENERGY_N_RATES; i++) {
            const int r = BAL_IN - BAL_RATE_IN + i;
            energies[i] += 0.5 * step * (rate_start[r] + rate_end[r]);
        }
        memcpy(rate_start, rate_end, sizeof rate_start);
    }
    /* rates and outputs at the end of the step (also the algebraic roots), where the last
     * sub-step has not evaluated them (a step of no length) */
    if (!evaluated_at_end && stage(m, &plan, h, x, m->dx, m->y, CIRCUIT_STAGE | CIRCUIT_OUTPUTS) != 0) {
        list_algebraic_failure(m, msg, msg_len);
        return 1;
    }
    memcpy(m->x, x, sizeof x);
    m->g.next_substep = dt > cap ? cap : dt;
    return check_results(m, msg, msg_len);
}
