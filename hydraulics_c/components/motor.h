/* Hydraulic motor: equations in motor.toml. */
#ifndef HYDRAULICS_COMPONENT_MOTOR_H
#define HYDRAULICS_COMPONENT_MOTOR_H
#include "component_types.h"
#endif
