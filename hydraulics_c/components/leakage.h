/* A laminar leakage conductance at the oil's temperature: the library's leakage parameters
 * are given at 40 C and scaled by nu(40 C)/nu(T) (oil_leakage_scale, oil.h). Shared by every
 * component with a leakage path; a zero conductance costs nothing. */
#ifndef HYDRAULICS_COMPONENT_LEAKAGE_H
#define HYDRAULICS_COMPONENT_LEAKAGE_H
#include "component_types.h"

static inline double leakage_at_temperature(double conductance, const CircuitGlobals *g) {
    return conductance > 0.0 ? conductance * oil_leakage_scale(&g->oil) : 0.0;
}

#endif
