/* Check valve: equations in check_valve.toml. */
#ifndef HYDRAULICS_COMPONENT_CHECK_VALVE_H
#define HYDRAULICS_COMPONENT_CHECK_VALVE_H
#include "component_types.h"
#endif
