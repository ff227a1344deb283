/* 4/3 proportional directional valve: equations in valve43.toml (seed 001 eqs. 17-18). */
#ifndef HYDRAULICS_COMPONENT_VALVE43_H
#define HYDRAULICS_COMPONENT_VALVE43_H
#include "component_types.h"

#define VALVE_FULL_SCALE_COMMAND 10.0 /* V for a fully open spool */

/* The saturated spool command U_cmd in [-1, 1] for a command in volts. */
double valve_spool_command(double command_volts);
#endif
