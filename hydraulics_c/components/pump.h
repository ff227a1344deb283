/* Fixed-displacement pump: equations in pump.toml. */
#ifndef HYDRAULICS_COMPONENT_PUMP_H
#define HYDRAULICS_COMPONENT_PUMP_H
#include "component_types.h"
#endif
