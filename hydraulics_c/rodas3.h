/* RODAS3, the one table of it: the hydraulics FMU's Rosenbrock doStep (circuit_model.c) and the
 * monolithic machine's stiff integrator (cosim/stepping/monolithic_rosenbrock.c) both step by it.
 *
 * Sandu, Verwer, Blom, Spee, Carmichael and Potra, "Benchmarking stiff ODE solvers for
 * atmospheric chemistry problems II: Rosenbrock solvers", Atmospheric Environment 31 (1997)
 * 3459-3472: four stages, order 3, L-stable and stiffly accurate, with an embedded order-2
 * solution. In the increment form of that paper, for a step dt from t with J = df/dy and
 * f_t = df/dt there,
 *   G = I / (gamma dt) - J,
 *   G k_i = f(t + alpha_i dt, y + sum_j a_ij k_j) + sum_j (c_ij / dt) k_j + dt gamma_i f_t,
 *   y_new = y + sum_i m_i k_i,   error estimate e = sum_i e_i k_i (= k_4),
 * one LU of G per step and three evaluations of f (stage 2 sits where stage 1 does: new_f 0). */
#ifndef HC_RODAS3_H
#define HC_RODAS3_H

#define ROS_STAGES 4
static const double ros_a[ROS_STAGES][ROS_STAGES] = { { 0 }, { 0 }, { 2.0, 0 }, { 2.0, 0, 1.0 } };
static const double ros_c[ROS_STAGES][ROS_STAGES] = { { 0 }, { 4.0 }, { 1.0, -1.0 }, { 1.0, -1.0, -8.0 / 3.0 } };
static const double ros_m[ROS_STAGES] = { 2.0, 0.0, 1.0, 1.0 };
static const double ros_e[ROS_STAGES] = { 0.0, 0.0, 0.0, 1.0 };
static const double ros_alpha[ROS_STAGES] = { 0.0, 0.0, 1.0, 1.0 };
static const double ros_gamma[ROS_STAGES] = { 0.5, 1.5, 0.0, 0.0 };
static const int ros_new_f[ROS_STAGES] = { 1, 0, 1, 1 };
#define ROS_ERROR_EXPONENT (1.0 / 3.0) /* the embedded estimate is of local order 3 */

#endif
