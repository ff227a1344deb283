/* Gas-charged accumulator: equations in accumulator.toml. */
#ifndef HYDRAULICS_COMPONENT_ACCUMULATOR_H
#define HYDRAULICS_COMPONENT_ACCUMULATOR_H
#include "component_types.h"
#endif
