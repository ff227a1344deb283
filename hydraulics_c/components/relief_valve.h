/* Pressure-relief valve: equations in relief_valve.toml. */
#ifndef HYDRAULICS_COMPONENT_RELIEF_VALVE_H
#define HYDRAULICS_COMPONENT_RELIEF_VALVE_H
#include "component_types.h"
#endif
