/* Counterbalance (load-holding) valve: equations in counterbalance_valve.toml. */
#ifndef HYDRAULICS_COMPONENT_COUNTERBALANCE_VALVE_H
#define HYDRAULICS_COMPONENT_COUNTERBALANCE_VALVE_H
#include "component_types.h"
#endif
