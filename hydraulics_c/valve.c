#include <math.h>
#include "orifice.h"
#include "valve.h"

double valve_spool_command(double command_volts) {
    if (!(command_volts == command_volts)) return 0.0; /* NaN: closed */
    double u = command_volts / VALVE_FULL_SCALE_COMMAND;
    return u > 1.0 ? 1.0 : (u < -1.0 ? -1.0 : u);
}

double valve_spool_rate(const ValveParams *valve, double spool, double command_volts) {
    return (valve_spool_command(command_volts) - spool) / valve->time_constant;
}

void valve43_flows(const ValveParams *valve, double spool, double p_P, double p_A,
                   double p_B, double p_T, double dp_lam, ValveFlows *out) {
    if (spool > 1.0) spool = 1.0;
    if (spool < -1.0) spool = -1.0;
    const double a_PA_BT = spool > 0.0 ? valve->flow_coefficient * spool : 0.0;
    const double a_PB_AT = spool < 0.0 ? -valve->flow_coefficient * spool : 0.0;
    const double G = valve->leakage_conductance > 0.0 ? valve->leakage_conductance : 0.0;

    double d_PA, d_BT, d_PB, d_AT;
    const double Q_PA = orifice_flow(a_PA_BT, p_P - p_A, dp_lam, &d_PA) + G * (p_P - p_A);
    const double Q_BT = orifice_flow(a_PA_BT, p_B - p_T, dp_lam, &d_BT) + G * (p_B - p_T);
    const double Q_PB = orifice_flow(a_PB_AT, p_P - p_B, dp_lam, &d_PB) + G * (p_P - p_B);
    const double Q_AT = orifice_flow(a_PB_AT, p_A - p_T, dp_lam, &d_AT) + G * (p_A - p_T);

    out->from_P = Q_PA + Q_PB;
    out->into_A = Q_PA - Q_AT;
    out->into_B = Q_PB - Q_BT;
    out->into_T = Q_BT + Q_AT;
    out->dfrom_P_dpP = d_PA + d_PB + 2.0 * G;
    out->dinto_A_dpA = -(d_PA + G) - (d_AT + G);
    out->dinto_B_dpB = -(d_PB + G) - (d_BT + G);
}
