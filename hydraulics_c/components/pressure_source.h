/* Constant-pressure pump (pressure source + throttle): equations in pressure_source.toml. */
#ifndef HYDRAULICS_COMPONENT_PRESSURE_SOURCE_H
#define HYDRAULICS_COMPONENT_PRESSURE_SOURCE_H
#include "component_types.h"
#endif
