#include <math.h>
#include <stdio.h>
#include "model.h"
#include "jib_model.h"

/* Integer-valued parameters are stored as doubles; accept only whole numbers. */
static int is_choice(double value, int low, int high) {
    return value == floor(value) && value >= low && value <= high;
}

/* A doStep longer than this many sub-steps is refused rather than left to run for hours. */
#define JIB_MAX_SUBSTEPS 1e8

#define FAIL(...) do { snprintf(msg, msg_len, __VA_ARGS__); return 1; } while (0)

static int check_actuator(const char *name, const ActuatorParams *a, const ActuatorInputs *in,
                          double cavitation, char *msg, size_t msg_len) {
    const CylinderParams *c = &a->cylinder;
    if (!(c->stroke > 2.0 * c->endstop_zone))
        FAIL("%s.stroke = %g m must exceed twice %s.endstopZone = %g m", name, c->stroke, name, c->endstop_zone);
    if (!(in->x >= 0.0 && in->x <= c->stroke))
        FAIL("%s.x = %g m is outside the stroke [0, %g] m (%s.stroke) at initialization",
             name, in->x, c->stroke, name);
    if (!(a->initial_pressure_A >= cavitation))
        FAIL("%s.pA0 = %g Pa is below the cavitation floor oil.cavitationPressure = %g Pa",
             name, a->initial_pressure_A, cavitation);
    if (!(a->initial_pressure_B >= cavitation))
        FAIL("%s.pB0 = %g Pa is below the cavitation floor oil.cavitationPressure = %g Pa",
             name, a->initial_pressure_B, cavitation);
    if (!(c->static_friction >= c->coulomb_friction))
        FAIL("%s.staticFriction = %g N must be >= %s.coulombFriction = %g N",
             name, c->static_friction, name, c->coulomb_friction);
    return 0;
}

static int check_parameters(const ModelData *m, char *msg, size_t msg_len) {
    const JibCircuitParams *p = &m->par;
    const OilParams *oil = &p->oil;
    if (!is_choice(oil->model, 0, OIL_N_MODELS - 1))
        FAIL("oil.model = %g must be 0 (constant), 1 (Merritt), 2 (polytropic air) or 3 (air + dissolution)", oil->model);
    if (!(oil->air_fraction >= 0.0 && oil->air_fraction < 1.0))
        FAIL("oil.airFraction = %g must be in [0, 1)", oil->air_fraction);
    if (lround(oil->model) == OIL_MODEL_AIR_DISSOLUTION
        && !(oil->critical_pressure - OIL_ATMOSPHERIC_PRESSURE > 2.0 * oil->dissolution_width))
        FAIL("oil.criticalPressure = %g Pa must exceed atmospheric %g Pa by more than twice "
             "oil.dissolutionWidth = %g Pa", oil->critical_pressure, OIL_ATMOSPHERIC_PRESSURE,
             oil->dissolution_width);
    if (!(oil->cavitation_pressure < p->supply.tank_pressure))
        FAIL("oil.cavitationPressure = %g Pa must be below tank.p = %g Pa",
             oil->cavitation_pressure, p->supply.tank_pressure);
    if (!(p->supply.pump_pressure > p->supply.tank_pressure))
        FAIL("pump.p = %g Pa must exceed tank.p = %g Pa", p->supply.pump_pressure, p->supply.tank_pressure);
    if (!(p->supply.relief_pressure >= p->supply.pump_pressure))
        FAIL("pump.reliefPressure = %g Pa must be >= pump.p = %g Pa",
             p->supply.relief_pressure, p->supply.pump_pressure);
    if (!is_choice(p->supply_node.method, 0, 1))
        FAIL("supply.method = %g must be 0 (lumped ODE) or 1 (singular perturbation)", p->supply_node.method);
    if (!(m->solver.internal_step > 0.0))
        FAIL("solver.internalStep = %g s must be > 0", m->solver.internal_step);
    if (check_actuator("lift", &p->lift, &m->in.lift, oil->cavitation_pressure, msg, msg_len)) return 1;
    if (check_actuator("tilt", &p->tilt, &m->in.tilt, oil->cavitation_pressure, msg, msg_len)) return 1;
    return 0;
}

static int check_inputs(const ModelData *m, char *msg, size_t msg_len) {
    const double v[12] = { m->in.lift.x, m->in.lift.v, m->in.lift.u, m->in.tilt.x, m->in.tilt.v, m->in.tilt.u,
                           m->in_der.lift_x, m->in_der.lift_v, m->in_der.lift_u,
                           m->in_der.tilt_x, m->in_der.tilt_v, m->in_der.tilt_u };
    static const char *names[12] = { "lift.x", "lift.v", "lift.u", "tilt.x", "tilt.v", "tilt.u",
                                     "d(lift.x)/dt", "d(lift.v)/dt", "d(lift.u)/dt",
                                     "d(tilt.x)/dt", "d(tilt.v)/dt", "d(tilt.u)/dt" };
    for (int i = 0; i < 12; i++)
        if (!isfinite(v[i])) FAIL("input %s = %g is not a finite number", names[i], v[i]);
    return 0;
}

/* State names in jib_state_to_vector order, for messages. */
static const char *const state_names[JIB_N_STATES] = { "lift.pA", "lift.pB", "lift.spool", "tilt.pA",
                                                       "tilt.pB", "tilt.spool", "supply.p" };

static int check_states(const ModelData *m, char *msg, size_t msg_len) {
    double y[JIB_N_STATES];
    jib_state_to_vector(&m->state, y);
    for (int i = 0; i < JIB_N_STATES; i++)
        if (!isfinite(y[i])) FAIL("state %s = %g is not a finite number", state_names[i], y[i]);
    return 0;
}

/* Finite states can still give non-finite rates (e.g. a spool state of 1e308
 * divided by tau_v): report it instead of handing inf or NaN to the solver. */
static int check_rates(const ModelData *m, char *msg, size_t msg_len) {
    double y[JIB_N_STATES];
    jib_state_to_vector(&m->der, y);
    for (int i = 0; i < JIB_N_STATES; i++)
        if (!isfinite(y[i])) FAIL("der(%s) = %g is not finite for the given states", state_names[i], y[i]);
    if (!isfinite(m->out.lift.F) || !isfinite(m->out.tilt.F))
        FAIL("rod force lift.F = %g N / tilt.F = %g N is not finite", m->out.lift.F, m->out.tilt.F);
    return 0;
}

int model_initialize(ModelData *m, double t, char *msg, size_t msg_len) {
    if (check_parameters(m, msg, msg_len) || check_inputs(m, msg, msg_len)) return 1;
    const JibCircuitParams *p = &m->par;
    m->state.lift.pA = p->lift.initial_pressure_A;
    m->state.lift.pB = p->lift.initial_pressure_B;
    m->state.tilt.pA = p->tilt.initial_pressure_A;
    m->state.tilt.pB = p->tilt.initial_pressure_B;
    m->state.lift.spool = 0.0; /* valves start centred; the spool then follows the command (eq. 17) */
    m->state.tilt.spool = 0.0;
    /* The supply node starts in equilibrium with the chambers in both methods,
     * so a lumped node begins without an artificial fast transient. */
    int it;
    m->state.supply_p = jib_supply_node_root(p, &m->state, p->supply.pump_pressure, &it);
    return model_derivatives(m, t, msg, msg_len);
}

int model_derivatives(ModelData *m, double t, char *msg, size_t msg_len) {
    (void)t;
    if (check_inputs(m, msg, msg_len) || check_states(m, msg, msg_len)) return 1;
    if (jib_circuit_evaluate(&m->par, &m->in, &m->state, &m->der, &m->out) != 0)
        FAIL("supply-node flow balance has no root in [oil.cavitationPressure, max pressure] (supply.p = %g Pa)",
             m->state.supply_p);
    return check_rates(m, msg, msg_len);
}

int model_do_step(ModelData *m, double t, double h, char *msg, size_t msg_len) {
    (void)t;
    if (!(h > 0.0) || !isfinite(h)) FAIL("communication step h = %g s must be > 0 and finite", h);
    if (check_inputs(m, msg, msg_len) || check_states(m, msg, msg_len)) return 1;
    if (h / m->solver.internal_step > JIB_MAX_SUBSTEPS)
        FAIL("communication step h = %g s would take %.3g RK4 sub-steps of solver.internalStep = %g s "
             "(allowed: at most %.0e per doStep, ~100 s of computing); use a shorter communication step "
             "or a larger solver.internalStep", h, h / m->solver.internal_step, m->solver.internal_step,
             JIB_MAX_SUBSTEPS);
    JibStiffestMode mode;
    const double lambda = jib_stiffest_mode(&m->par, &mode);
    const double step = m->solver.internal_step < h ? m->solver.internal_step : h;
    if (step * lambda > RK4_STABILITY_LIMIT) {
        static const char *const what[] = {
            "the stiffest chamber", "the lift valve spool, 1/lift.valveTimeConstant",
            "the tilt valve spool, 1/tilt.valveTimeConstant", "the lumped supply node (supply.method = 0)" };
        static const char *const remedy[] = {
            "; the chamber bound grows with oil.bulkModulus and the valve coefficients and shrinks with "
            "orifice.laminarPressureDrop and the dead and hose volumes",
            "; or a larger lift.valveTimeConstant", "; or a larger tilt.valveTimeConstant",
            "; or use supply.method = 1 (singular perturbation) or a larger supply.V" };
        FAIL("solver.internalStep = %g s is beyond the RK4 stability limit of this circuit; allowed: "
             "solver.internalStep <= %.3g s (= %.2f/|lambda|, |lambda| <= %.3g 1/s of %s)%s",
             m->solver.internal_step, RK4_STABILITY_LIMIT / lambda, RK4_STABILITY_LIMIT, lambda,
             what[mode], remedy[mode]);
    }
    int status = jib_integrate(&m->par, &m->in, &m->in_der, &m->state, h, m->solver.internal_step, &m->der, &m->out);
    if (status == -2)
        FAIL("a state became non-finite in the step from t = %g s (h = %g s)", t, h);
    if (status != 0)
        FAIL("supply-node flow balance has no root in the step from t = %g s", t);
    return 0;
}
