/* Double-acting hydraulic cylinder, seed 001 eqs. 13-16.
 *
 * Stroke x [m] from fully retracted (0) to fully extended (l), rate v = dx/dt.
 * Chamber volumes (eq. 13, plus dead and hose volumes):
 *   V_A = x A_A + V_A,dead + V_A,hose,   V_B = (l - x) A_B + V_B,dead + V_B,hose,
 * so dV_A/dt = A_A v and dV_B/dt = -A_B v (eqs. 14-15). x is clamped to [0, l]
 * for the volumes, and the rate that would push the piston through a stop is
 * dropped, so V and dV/dt stay consistent and positive whatever the master sends.
 * Rod force (eq. 16 plus end stops), positive pushes the rod out:
 *   F = p_A A_A - p_B A_B - F_friction(v) + F_endstop(x, v).
 * Friction, smooth Stribeck + viscous:
 *   F_friction = [F_C + (F_S - F_C) exp(-(v/v_s)^2)] tanh(v/v_t) + sigma v.
 * End stops: a spring-damper acting only within end_zone of either end,
 *   pen = end_zone - x (bottom) or x - (l - end_zone) (top),
 *   |F| = k pen + c pen/end_zone * (closing speed), never pulling,
 * which is zero at the zone boundary (continuous entry) and stiff at the stop.
 */
#ifndef HYDRAULICS_CYLINDER_H
#define HYDRAULICS_CYLINDER_H

typedef struct {
    double area_A;            /* piston side [m2] */
    double area_B;            /* annulus (rod) side [m2] */
    double stroke;            /* l [m] */
    double dead_volume_A;     /* [m3] at x = 0 */
    double dead_volume_B;     /* [m3] at x = l */
    double hose_volume_A;     /* valve port A to chamber A [m3] */
    double hose_volume_B;     /* valve port B to chamber B [m3] */
    double coulomb_friction;  /* F_C [N] */
    double static_friction;   /* F_S [N] */
    double stribeck_velocity; /* v_s [m/s] */
    double tanh_velocity;     /* v_t [m/s], regularisation of sign(v) */
    double viscous_friction;  /* sigma [N s/m] */
    double endstop_stiffness; /* k [N/m] */
    double endstop_damping;   /* c [N s/m] at full penetration */
    double endstop_zone;      /* [m] */
} CylinderParams;

typedef struct {
    double volume_A, volume_B;         /* [m3] total, hose included */
    double volume_rate_A, volume_rate_B; /* dV/dt [m3/s] */
} CylinderVolumes;

void cylinder_volumes(const CylinderParams *cyl, double x, double v, CylinderVolumes *out);
double cylinder_friction_force(const CylinderParams *cyl, double v);
double cylinder_endstop_force(const CylinderParams *cyl, double x, double v);
/* eq. 16 with friction and end stops */
double cylinder_rod_force(const CylinderParams *cyl, double p_A, double p_B, double x, double v);

#endif
