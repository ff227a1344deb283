/* Variable-displacement pump with load-sensing and pressure-cut-off compensators: equations in ls_pump.toml. */
#ifndef HYDRAULICS_COMPONENT_LS_PUMP_H
#define HYDRAULICS_COMPONENT_LS_PUMP_H
#include "component_types.h"
#endif
