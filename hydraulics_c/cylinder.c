#include <math.h>
#include "cylinder.h"

void cylinder_volumes(const CylinderParams *cyl, double x, double v, CylinderVolumes *out) {
    const double l = cyl->stroke;
    double x_in = x, v_in = v;
    if (!(x_in == x_in)) x_in = 0.5 * l; /* NaN: stay finite; the model rejects it earlier */
    if (!(v_in == v_in)) v_in = 0.0;
    if (x_in <= 0.0) {
        x_in = 0.0;
        if (v_in < 0.0) v_in = 0.0; /* piston on the bottom stop cannot retract further */
    } else if (x_in >= l) {
        x_in = l;
        if (v_in > 0.0) v_in = 0.0;
    }
    out->volume_A = x_in * cyl->area_A + cyl->dead_volume_A + cyl->hose_volume_A;
    out->volume_B = (l - x_in) * cyl->area_B + cyl->dead_volume_B + cyl->hose_volume_B;
    out->volume_rate_A = cyl->area_A * v_in;
    out->volume_rate_B = -cyl->area_B * v_in;
}

double cylinder_friction_force(const CylinderParams *cyl, double v) {
    const double s = v / cyl->stribeck_velocity;
    const double level = cyl->coulomb_friction
                       + (cyl->static_friction - cyl->coulomb_friction) * exp(-s * s);
    return level * tanh(v / cyl->tanh_velocity) + cyl->viscous_friction * v;
}

double cylinder_endstop_force(const CylinderParams *cyl, double x, double v) {
    const double zone = cyl->endstop_zone;
    if (!(zone > 0.0)) return 0.0;
    const double pen_bottom = zone - x;
    const double pen_top = x - (cyl->stroke - zone);
    if (pen_bottom > 0.0) {
        /* pushes the rod out (positive); closing speed is -v */
        double f = cyl->endstop_stiffness * pen_bottom
                 - cyl->endstop_damping * (pen_bottom < zone ? pen_bottom / zone : 1.0) * v;
        return f > 0.0 ? f : 0.0;
    }
    if (pen_top > 0.0) {
        double f = cyl->endstop_stiffness * pen_top
                 + cyl->endstop_damping * (pen_top < zone ? pen_top / zone : 1.0) * v;
        return f > 0.0 ? -f : 0.0;
    }
    return 0.0;
}

double cylinder_rod_force(const CylinderParams *cyl, double p_A, double p_B, double x, double v) {
    return p_A * cyl->area_A - p_B * cyl->area_B - cylinder_friction_force(cyl, v)
         + cylinder_endstop_force(cyl, x, v);
}
