#include <stddef.h>
#include <math.h>
#include "orifice.h"
#include "jib_circuit.h"

void jib_state_to_vector(const JibCircuitState *s, double *y) {
    y[0] = s->lift.pA; y[1] = s->lift.pB; y[2] = s->lift.spool;
    y[3] = s->tilt.pA; y[4] = s->tilt.pB; y[5] = s->tilt.spool;
    y[6] = s->supply_p;
}

void jib_state_from_vector(JibCircuitState *s, const double *y) {
    s->lift.pA = y[0]; s->lift.pB = y[1]; s->lift.spool = y[2];
    s->tilt.pA = y[3]; s->tilt.pB = y[4]; s->tilt.spool = y[5];
    s->supply_p = y[6];
}

static double floored(double p, double floor_p) {
    return (p > floor_p) ? p : floor_p; /* NaN also maps to the floor */
}

/* Supply-node flow balance: pump in, relief and both valves' P ports out. */
typedef struct {
    const JibCircuitParams *par;
    double lift_pA, lift_pB, lift_spool, tilt_pA, tilt_pB, tilt_spool;
} SupplyNode;

static double supply_node_balance(void *context, double p_s, double *dsum_dp) {
    const SupplyNode *n = (const SupplyNode *)context;
    const JibCircuitParams *par = n->par;
    const double dp_lam = par->laminar_pressure_drop;
    const double p_T = par->supply.tank_pressure;
    double d_pump, d_relief;
    ValveFlows lift, tilt;
    const double Q_pump = supply_pump_flow(&par->supply, p_s, dp_lam, &d_pump);
    const double Q_relief = supply_relief_flow(&par->supply, p_s, &d_relief);
    valve43_flows(&par->lift.valve, n->lift_spool, p_s, n->lift_pA, n->lift_pB, p_T, dp_lam, &lift);
    valve43_flows(&par->tilt.valve, n->tilt_spool, p_s, n->tilt_pA, n->tilt_pB, p_T, dp_lam, &tilt);
    *dsum_dp = d_pump - d_relief - lift.dfrom_P_dpP - tilt.dfrom_P_dpP;
    return Q_pump - Q_relief - lift.from_P - tilt.from_P;
}

static SupplyNode supply_node_at(const JibCircuitParams *par, const JibCircuitState *s) {
    const double fl = par->oil.cavitation_pressure;
    SupplyNode n = { par,
        floored(s->lift.pA, fl), floored(s->lift.pB, fl), s->lift.spool,
        floored(s->tilt.pA, fl), floored(s->tilt.pB, fl), s->tilt.spool };
    return n;
}

double jib_supply_node_root(const JibCircuitParams *par, const JibCircuitState *state,
                            double p_guess, int *iterations) {
    SupplyNode node = supply_node_at(par, state);
    /* Bracket: at the floor every flow points into the node (sum > 0); at the
     * highest pressure around it every flow points out (sum <= 0). */
    double p_low = par->oil.cavitation_pressure;
    double p_high = par->supply.pump_pressure;
    const double around[] = { node.lift_pA, node.lift_pB, node.tilt_pA, node.tilt_pB,
                              par->supply.tank_pressure };
    for (int k = 0; k < 5; k++) if (around[k] > p_high) p_high = around[k];
    double root;
    int it = small_volume_solve(supply_node_balance, &node, p_low, p_high, p_guess, &root);
    if (iterations) *iterations = it;
    return root;
}

/* Chamber rates (eq. 11) and outputs of one actuator for a known p_s. */
static void actuator_evaluate(const JibCircuitParams *par, const ActuatorParams *act,
                              const ActuatorInputs *in, const ActuatorState *s, double p_s,
                              ActuatorState *rate, ActuatorOutputs *out) {
    const OilParams *oil = &par->oil;
    const double fl = oil->cavitation_pressure;
    const double pA = floored(s->pA, fl), pB = floored(s->pB, fl);
    ValveFlows q;
    CylinderVolumes vol;
    valve43_flows(&act->valve, s->spool, p_s, pA, pB, par->supply.tank_pressure,
                  par->laminar_pressure_drop, &q);
    cylinder_volumes(&act->cylinder, in->x, in->v, &vol);

    const double betaA = oil_bulk_modulus_with_hose(oil, oil_bulk_modulus(oil, pA),
                                                    act->cylinder.hose_volume_A / vol.volume_A);
    const double betaB = oil_bulk_modulus_with_hose(oil, oil_bulk_modulus(oil, pB),
                                                    act->cylinder.hose_volume_B / vol.volume_B);
    double dpA = betaA / vol.volume_A * (q.into_A - vol.volume_rate_A);
    double dpB = betaB / vol.volume_B * (q.into_B - vol.volume_rate_B);
    if (s->pA <= fl && dpA < 0.0) dpA = 0.0; /* cavitating: the pressure stays on the floor */
    if (s->pB <= fl && dpB < 0.0) dpB = 0.0;
    rate->pA = dpA;
    rate->pB = dpB;
    rate->spool = valve_spool_rate(&act->valve, s->spool, in->u);

    out->friction = cylinder_friction_force(&act->cylinder, in->v);
    out->endstop = cylinder_endstop_force(&act->cylinder, in->x, in->v);
    out->F = pA * act->cylinder.area_A - pB * act->cylinder.area_B - out->friction + out->endstop;
    out->QA = q.into_A;
    out->QB = q.into_B;
    out->VA = vol.volume_A;
    out->VB = vol.volume_B;
    out->betaA = betaA;
    out->betaB = betaB;
}

int jib_circuit_evaluate(const JibCircuitParams *par, const JibCircuitInputs *in,
                         JibCircuitState *state, JibCircuitState *rate, JibCircuitOutputs *out) {
    const OilParams *oil = &par->oil;
    const double fl = oil->cavitation_pressure;
    int status = 0;
    double p_s;
    if (lround(par->supply_node.method) == SMALL_VOLUME_SINGULAR_PERTURBATION) {
        int it;
        p_s = jib_supply_node_root(par, state, state->supply_p, &it);
        if (it < 0) status = -1;
        state->supply_p = p_s;
        rate->supply_p = 0.0;
        out->supply_iterations = it;
    } else {
        p_s = floored(state->supply_p, fl);
        double d;
        SupplyNode node = supply_node_at(par, state);
        const double net = supply_node_balance(&node, p_s, &d);
        double dps = small_volume_pressure_rate(oil_bulk_modulus(oil, p_s), par->supply_node.volume, net);
        if (state->supply_p <= fl && dps < 0.0) dps = 0.0;
        rate->supply_p = dps;
        out->supply_iterations = 0.0;
    }
    out->pump_flow = supply_pump_flow(&par->supply, p_s, par->laminar_pressure_drop, NULL);
    out->relief_flow = supply_relief_flow(&par->supply, p_s, NULL);
    actuator_evaluate(par, &par->lift, &in->lift, &state->lift, p_s, &rate->lift, &out->lift);
    actuator_evaluate(par, &par->tilt, &in->tilt, &state->tilt, p_s, &rate->tilt, &out->tilt);
    return status;
}
