/* Pump and tank.
 *
 * Pump: an ideal pressure source p_pump (a pressure-compensated pump far from
 * its flow limit) behind a throttle into the supply node; the throttle is a
 * turbulent orifice with opening a_thr (orifice.h), so Q_pump = a_thr f(p_pump - p_s).
 * Relief valve from the supply node to tank: a linear characteristic
 * Q_relief = G_relief (p_s - p_relief) above the cracking pressure, its corner
 * smoothed over SUPPLY_RELIEF_CORNER (C1) so Newton on the node balance is smooth.
 * The node can exceed p_pump when a loaded cylinder drives oil back through an
 * open valve (the seed's circuit has no load-check valve). The throttle then
 * passes that flow back into the source (no pump check valve: the idealisation
 * of Hopsan's pressure source + orifice), so the node rises above p_pump only
 * by the throttle's drop, and the relief caps whatever exceeds its cracking pressure.
 * Tank: constant pressure p_T.
 */
#ifndef HYDRAULICS_SUPPLY_H
#define HYDRAULICS_SUPPLY_H

#define SUPPLY_RELIEF_CORNER 1e5 /* Pa, width of the smoothed cracking corner */

typedef struct {
    double pump_pressure;        /* p_pump [Pa abs] */
    double throttle_coefficient; /* a_thr [m3/(s Pa^0.5)] */
    double relief_pressure;      /* cracking pressure [Pa abs] */
    double relief_conductance;   /* G_relief [m3/(s Pa)] above cracking */
    double tank_pressure;        /* p_T [Pa abs] */
} SupplyParams;

/* Flow from the pump into the supply node at node pressure p_s [m3/s];
 * dQ_dps receives its derivative with respect to p_s (<= 0). */
double supply_pump_flow(const SupplyParams *s, double p_s, double dp_lam, double *dQ_dps);

/* Flow from the supply node through the relief valve to tank [m3/s] (>= 0);
 * dQ_dps receives its derivative (>= 0). */
double supply_relief_flow(const SupplyParams *s, double p_s, double *dQ_dps);

#endif
