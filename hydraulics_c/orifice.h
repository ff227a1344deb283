/* Orifice flow laws with a laminar region near zero pressure drop.
 *
 * Turbulent law Q = a sign(dp) sqrt|dp| with opening coefficient
 *   a = C_v U            valve, seed 001 eq. 18 (the printed "2Uc" is absorbed in C_v)
 *   a = C_d A sqrt(2/rho) sharp-edged orifice, seed 001 eq. 12.
 * Its slope a/(2 sqrt|dp|) is infinite at dp = 0, which would make Newton on a
 * flow balance and the stiffness of a nearly balanced volume unbounded. Below
 * |dp| < dp_lam the law is replaced by the odd cubic
 *   Q = a (dp/sqrt(dp_lam)) (5/4 - dp^2/(4 dp_lam^2)),
 * which meets the root law with equal value and slope at |dp| = dp_lam (C1), is
 * monotone, and has the finite slope 5a/(4 sqrt(dp_lam)) at dp = 0. Default
 * dp_lam = 2 bar (as Chrono's actuator): 2.5 % of the 80 bar supply, so full-flow
 * operating points (tens of bar across an edge) are on the root law, while the
 * slope, and with it the node eigenvalue beta/V dQ/dp, is capped.
 */
#ifndef HYDRAULICS_ORIFICE_H
#define HYDRAULICS_ORIFICE_H

/* Q [m3/s] through an opening a [m3/(s Pa^0.5)] for the drop dp [Pa] (positive
 * dp gives positive Q); dQ_ddp receives dQ/d(dp) (may be NULL). a <= 0 is closed. */
double orifice_flow(double a, double dp, double dp_lam, double *dQ_ddp);

/* d^2Q/d(dp)^2 of the same law: -3 a dp / (2 dp_lam^2 sqrt(dp_lam)) on the laminar cubic,
 * -a sign(dp) / (4 |dp|^(3/2)) on the root law (0 at dp = 0 and for a closed opening). */
double orifice_flow_second_derivative(double a, double dp, double dp_lam);

/* Opening coefficient of a sharp-edged orifice, seed 001 eq. 12:
 * a = C_d A sqrt(2/rho), so that Q = a sqrt(dp) = C_d A sqrt(2 dp/rho). */
double orifice_turbulent_coefficient(double discharge_coefficient, double area, double density);

#endif
