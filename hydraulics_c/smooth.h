/* Smooth switching functions shared by the valve components. */
#ifndef HYDRAULICS_SMOOTH_H
#define HYDRAULICS_SMOOTH_H

/* C1 step from 0 (z <= 0) to 1 (z >= 1): 3z^2 - 2z^3 between; *ds_dz its slope. */
static inline double smooth_step(double z, double *ds_dz) {
    if (!(z > 0.0)) { if (ds_dz) *ds_dz = 0.0; return 0.0; }
    if (z >= 1.0) { if (ds_dz) *ds_dz = 0.0; return 1.0; }
    if (ds_dz) *ds_dz = 6.0 * z * (1.0 - z);
    return z * z * (3.0 - 2.0 * z);
}

/* Its second derivative 6 - 12z between 0 and 1, 0 outside (it jumps at both ends: S is C1). */
static inline double smooth_step_curvature(double z) {
    return (z > 0.0 && z < 1.0) ? 6.0 - 12.0 * z : 0.0;
}

#endif
