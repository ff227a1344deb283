/* Double-acting hydraulic cylinder: equations in cylinder.toml (seed 001 eqs. 13-16). */
#ifndef HYDRAULICS_COMPONENT_CYLINDER_H
#define HYDRAULICS_COMPONENT_CYLINDER_H
#include "component_types.h"

double cylinder_friction_force(const CylinderParams *p, double v);
double cylinder_endstop_force(const CylinderParams *p, double x, double v);
#endif
