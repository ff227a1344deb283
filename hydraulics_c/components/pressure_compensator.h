/* Post-compensated (flow-sharing) pressure compensator: equations in pressure_compensator.toml. */
#ifndef HYDRAULICS_COMPONENT_PRESSURE_COMPENSATOR_H
#define HYDRAULICS_COMPONENT_PRESSURE_COMPENSATOR_H
#include "component_types.h"
#endif
