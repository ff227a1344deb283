/* The jib-crane hydraulic circuit of seed 001 Fig. 3.
 *
 *   pump (p_pump) --throttle--> supply node (small volume, p_s) --+--> lift 4/3 valve --hoses--> lift cylinder A/B
 *                                   |                             +--> tilt 4/3 valve --hoses--> tilt cylinder A/B
 *                                   +--relief--> tank (p_T) <------- both valves' T ports
 *
 * States (7): per actuator the chamber pressures p_A, p_B and the spool U, plus
 * the supply-node pressure p_s. Chamber pressures follow seed 001 eq. 11,
 *   dp/dt = beta(p)/V (Q_valve - dV/dt),
 * with beta = beta_e(p) (oil.h) at each chamber's own pressure, in series with the
 * hose compliance of that chamber's hose share, V and dV/dt from cylinder.h.
 * The supply node is either lumped (eq. 11, rigid) or, in singular-perturbation
 * mode, the root of its flow balance; then its state is overwritten with the root
 * and its rate is zero, so the state vector keeps a fixed size of 7 in both modes.
 * Pressures are floored at the cavitation pressure before use, and a pressure on
 * the floor is not allowed to fall further (its negative rate is set to zero).
 */
#ifndef HYDRAULICS_JIB_CIRCUIT_H
#define HYDRAULICS_JIB_CIRCUIT_H

#include "oil.h"
#include "valve.h"
#include "cylinder.h"
#include "supply.h"
#include "small_volume.h"

typedef struct {
    ValveParams valve;
    CylinderParams cylinder;
    double initial_pressure_A; /* [Pa abs] p_A at initialization */
    double initial_pressure_B; /* [Pa abs] p_B at initialization */
} ActuatorParams;

typedef struct {
    OilParams oil;
    SupplyParams supply;
    SmallVolumeParams supply_node;
    ActuatorParams lift, tilt;
    double laminar_pressure_drop; /* dp_lam [Pa] of every orifice law (orifice.h) */
} JibCircuitParams;

typedef struct {
    double x; /* stroke from fully retracted [m] */
    double v; /* stroke rate [m/s] */
    double u; /* valve command [V] */
} ActuatorInputs;

typedef struct {
    ActuatorInputs lift, tilt;
} JibCircuitInputs;

typedef struct {
    double pA;    /* [Pa abs] */
    double pB;    /* [Pa abs] */
    double spool; /* [-1, 1] */
} ActuatorState;

#define JIB_N_STATES 7
typedef struct {
    ActuatorState lift, tilt;
    double supply_p; /* [Pa abs] */
} JibCircuitState;

typedef struct {
    double F;                 /* rod force, friction and end stops included [N] */
    double friction;          /* friction force [N] */
    double endstop;           /* end-stop force [N] */
    double QA, QB;            /* valve flow into chambers A, B [m3/s] */
    double VA, VB;            /* chamber volumes with hoses [m3] */
    double betaA, betaB;      /* effective bulk moduli (hose included) [Pa] */
} ActuatorOutputs;

typedef struct {
    ActuatorOutputs lift, tilt;
    double pump_flow;         /* pump into supply node [m3/s] */
    double relief_flow;       /* supply node to tank [m3/s] */
    double supply_iterations; /* Newton iterations of the last node solve */
} JibCircuitOutputs;

/* Packs/unpacks the state struct to a plain vector of JIB_N_STATES doubles in the
 * order lift.pA, lift.pB, lift.spool, tilt.pA, tilt.pB, tilt.spool, supply.p. */
void jib_state_to_vector(const JibCircuitState *s, double *y);
void jib_state_from_vector(JibCircuitState *s, const double *y);

/* Rates of all states and the outputs at (state, inputs). In singular-
 * perturbation mode state->supply_p is set to the flow-balance root (the warm
 * start is its previous value). Returns 0, or -1 if the node solve failed. */
int jib_circuit_evaluate(const JibCircuitParams *par, const JibCircuitInputs *in,
                         JibCircuitState *state, JibCircuitState *rate, JibCircuitOutputs *out);

/* The supply-node pressure that balances its flows for the given chamber
 * pressures and spools (singular-perturbation root). */
double jib_supply_node_root(const JibCircuitParams *par, const JibCircuitState *state,
                            double p_guess, int *iterations);

#endif
