/* Fixed orifice / throttle: equations in orifice.toml (seed 001 eq. 12). */
#ifndef HYDRAULICS_COMPONENT_ORIFICE_H
#define HYDRAULICS_COMPONENT_ORIFICE_H
#include "component_types.h"
#endif
