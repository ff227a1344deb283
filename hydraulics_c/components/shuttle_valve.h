/* Shuttle valve: equations in shuttle_valve.toml. */
#ifndef HYDRAULICS_COMPONENT_SHUTTLE_VALVE_H
#define HYDRAULICS_COMPONENT_SHUTTLE_VALVE_H
#include "component_types.h"
#endif
