/* 4/3 proportional directional valve, closed centre, with first-order spool.
 *
 * Spool U in [-1, 1]; U > 0 opens P->A and B->T, U < 0 opens P->B and A->T,
 * each metering edge with the opening a = C_v |U| of seed 001 eq. 18.
 * Spool dynamics, seed 001 eq. 17: dU/dt = (U_cmd - U)/tau_v with the command
 * u in volts mapped +-10 V <-> U_cmd = +-1 and saturated there.
 * Optional leakage: a laminar conductance G across each of the four spool lands
 * (P-A, P-B, A-T, B-T), present at any spool position.
 */
#ifndef HYDRAULICS_VALVE_H
#define HYDRAULICS_VALVE_H

#define VALVE_FULL_SCALE_COMMAND 10.0 /* V for a fully open spool */

typedef struct {
    double flow_coefficient;     /* C_v [m3/(s Pa^0.5)] at U = 1 */
    double time_constant;        /* tau_v [s] */
    double leakage_conductance;  /* G [m3/(s Pa)] per spool land */
} ValveParams;

/* Flows through the valve, signed as flows INTO the named port's node:
 * Q_A, Q_B into the chambers; Q_P out of the supply node is -Q_from_P. */
typedef struct {
    double from_P;   /* flow leaving the P port node into the valve [m3/s] */
    double into_A;   /* flow entering chamber A [m3/s] */
    double into_B;   /* flow entering chamber B [m3/s] */
    double into_T;   /* flow entering the tank [m3/s] */
    double dfrom_P_dpP; /* d from_P / d p_P, for the supply-node Newton [m3/(s Pa)] */
    double dinto_A_dpA; /* d into_A / d p_A (<= 0) */
    double dinto_B_dpB; /* d into_B / d p_B (<= 0) */
} ValveFlows;

/* The saturated spool command U_cmd in [-1, 1] for a command in volts. */
double valve_spool_command(double command_volts);

/* Spool rate dU/dt, seed 001 eq. 17. */
double valve_spool_rate(const ValveParams *valve, double spool, double command_volts);

/* All port flows for spool U and the four port pressures [Pa]. */
void valve43_flows(const ValveParams *valve, double spool, double p_P, double p_A,
                   double p_B, double p_T, double dp_lam, ValveFlows *out);

#endif
