#include <math.h>
#include <stdio.h>
#include "cylinder.h"

double cylinder_friction_force(const CylinderParams *p, double v) {
    const double s = v / p->stribeckVelocity;
    const double level = p->coulombFriction + (p->staticFriction - p->coulombFriction) * exp(-s * s);
    return level * tanh(v / p->frictionTanhVelocity) + p->viscousFriction * v;
}

double cylinder_endstop_force(const CylinderParams *p, double x, double v) {
    const double zone = p->endstopZone;
    if (!(zone > 0.0)) return 0.0;
    const double pen_bottom = zone - x;
    const double pen_top = x - (p->stroke - zone);
    if (pen_bottom > 0.0) { /* pushes the rod out (positive); closing speed is -v */
        const double f = p->endstopStiffness * pen_bottom
                       - p->endstopDamping * (pen_bottom < zone ? pen_bottom / zone : 1.0) * v;
        return f > 0.0 ? f : 0.0;
    }
    if (pen_top > 0.0) {
        const double f = p->endstopStiffness * pen_top
                       + p->endstopDamping * (pen_top < zone ? pen_top / zone : 1.0) * v;
        return f > 0.0 ? -f : 0.0;
    }
    return 0.0;
}

void cylinder_evaluate(ComponentIO *io) {
    const CylinderParams *p = (const CylinderParams *)io->par;
    const double x = io->u[CYLINDER_IN_X], v = io->u[CYLINDER_IN_V];
    const double l = p->stroke;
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
    /* eqs. 13-15: the chambers' volumes and -dV/dt as flows into their nodes */
    io->volume[CYLINDER_PORT_A] = x_in * p->areaA + p->deadVolumeA;
    io->volume[CYLINDER_PORT_B] = (l - x_in) * p->areaB + p->deadVolumeB;
    io->dq_dp[0][0] = io->dq_dp[0][1] = io->dq_dp[1][0] = io->dq_dp[1][1] = 0.0; /* flows follow the motion */
    io->q[CYLINDER_PORT_A] = -(p->areaA * v_in);
    io->q[CYLINDER_PORT_B] = -(-p->areaB * v_in);
    const double friction = cylinder_friction_force(p, v);
    const double endstop = cylinder_endstop_force(p, x, v);
    io->y[CYLINDER_OUT_FRICTION] = friction;
    io->y[CYLINDER_OUT_ENDSTOPFORCE] = endstop;
    /* eq. 16 */
    io->y[CYLINDER_OUT_F] = io->p[CYLINDER_PORT_A] * p->areaA - io->p[CYLINDER_PORT_B] * p->areaB
                          - friction + endstop;
}

void cylinder_bounds(const ComponentIO *io, ComponentBounds *b) {
    const CylinderParams *p = (const CylinderParams *)io->par;
    b->volume_min[CYLINDER_PORT_A] = p->deadVolumeA;
    b->volume_min[CYLINDER_PORT_B] = p->deadVolumeB;
}

int cylinder_check(const ComponentIO *io, const char *const *par, const char *const *in, char *msg, size_t len) {
    const CylinderParams *p = (const CylinderParams *)io->par;
    const double x = io->u[CYLINDER_IN_X];
    if (!(p->stroke > 2.0 * p->endstopZone)) {
        snprintf(msg, len, "%s = %g m must exceed twice %s = %g m", par[CYLINDER_PAR_STROKE], p->stroke,
                 par[CYLINDER_PAR_ENDSTOPZONE], p->endstopZone);
        return 1;
    }
    if (!(x >= 0.0 && x <= p->stroke)) {
        snprintf(msg, len, "%s = %g m is outside the stroke [0, %g] m (%s) at initialization", in[CYLINDER_IN_X],
                 x, p->stroke, par[CYLINDER_PAR_STROKE]);
        return 1;
    }
    if (!(p->staticFriction >= p->coulombFriction)) {
        snprintf(msg, len, "%s = %g N must be >= %s = %g N", par[CYLINDER_PAR_STATICFRICTION], p->staticFriction,
                 par[CYLINDER_PAR_COULOMBFRICTION], p->coulombFriction);
        return 1;
    }
    return 0;
}
