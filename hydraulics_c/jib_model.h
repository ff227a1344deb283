/* The jib-crane hydraulics as an FMI model (fmu_build/c/model.h contract).
 *
 * ModelData is the whole model: parameters, inputs, states, derivatives and
 * outputs, all doubles, no pointers. Its fields are named in the variable table
 * jib_hydraulics.toml (e.g. "lift.pA" -> state.lift.pA); the table is the one
 * source of truth for names, units, start values and ranges.
 *
 * Model Exchange: model_derivatives uses the inputs lift.x, lift.v, tilt.x,
 * tilt.v directly. Co-Simulation: model_do_step starts from the inputs of t_k,
 * moves the strokes as x_k + v_k (t - t_k) + a (t - t_k)^2 / 2 and the valve
 * commands as u_k + du (t - t_k) inside the step, a and du the input derivatives
 * in in_der (set by fmi2SetRealInputDerivatives, 0 by default; der(x) is stored
 * but unused, v being the stroke rate; integrator.h).
 * States: lift.pA, lift.pB, lift.spool, tilt.pA, tilt.pB, tilt.spool, supply.p.
 * With supply.method = 1 (singular perturbation) supply.p stays a state with a
 * zero derivative whose value each evaluation overwrites with the flow-balance
 * root, so the number of states is 7 in both methods.
 */
#ifndef HYDRAULICS_JIB_MODEL_H
#define HYDRAULICS_JIB_MODEL_H

#include "jib_circuit.h"
#include "integrator.h"

typedef struct {
    JibCircuitParams par;
    SolverParams solver;
    JibCircuitInputs in;
    JibInputDerivatives in_der; /* d(input)/dt over the CS step (table: derivative_field) */
    JibCircuitState state;
    JibCircuitState der;
    JibCircuitOutputs out;
} ModelData;

#endif
