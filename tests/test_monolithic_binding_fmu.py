"""The cffi binding the monolithic coupling uses and the FMU (Model Exchange through
fmpy) evaluate the same C: for the same state and inputs, fmi2GetDerivatives after
fmi2SetContinuousStates equals CompiledModel.derivatives to rounding — in the lumped
and in the singular-perturbation mode of the supply node."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from cosim.machine.hydraulics import JibHydraulics


def random_points(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        state = {
            "lift.pA": rng.uniform(2e5, 150e5),
            "lift.pB": rng.uniform(1e5, 60e5),
            "lift.spool": rng.uniform(-1, 1),
            "tilt.pA": rng.uniform(2e5, 150e5),
            "tilt.pB": rng.uniform(1e5, 60e5),
            "tilt.spool": rng.uniform(-1, 1),
            "supply.p": rng.uniform(10e5, 85e5),
        }
        inputs = {
            "lift.x": rng.uniform(0.02, 0.48),
            "lift.v": rng.uniform(-0.2, 0.2),
            "lift.u": rng.uniform(-10, 10),
            "tilt.x": rng.uniform(0.02, 0.48),
            "tilt.v": rng.uniform(-0.2, 0.2),
            "tilt.u": rng.uniform(-10, 10),
        }
        yield state, inputs


@pytest.mark.parametrize("method", [0, 1])
def test_binding_and_fmu_model_exchange_give_the_same_derivatives(build_fmu_factory, tmp_path, method):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    values = {"supply.method": method, "supply.V": 1e-6}
    fmu = build_fmu_factory("jib-hydraulics", values=values)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    # the order of the FMU's continuous states: the derivatives' order in ModelStructure
    state_names = [d.variable.derivative.name for d in md.derivatives]
    folder = extract(str(fmu), str(tmp_path / "x"))
    me = FMU2Model(
        guid=md.guid, unzipDirectory=folder, modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me"
    )
    me.instantiate()
    me.setupExperiment(startTime=0.0)
    me.enterInitializationMode()
    me.exitInitializationMode()
    me.enterContinuousTimeMode()

    binding = JibHydraulics()
    binding.set_many(values)
    binding.initialize()
    assert state_names == binding.state_names
    n = len(state_names)
    x = (ctypes.c_double * n)()
    dx = (ctypes.c_double * n)()
    largest_rate = 0.0
    for state, inputs in random_points(25, seed=5 + method):
        names = list(inputs)
        me.setReal([vr[k] for k in names], [inputs[k] for k in names])
        x[:] = [state[k] for k in state_names]
        me.setContinuousStates(x, n)
        me.getDerivatives(dx, n)
        fmu_rates = np.array(dx[:])
        fmu_force = me.getReal([vr["lift.F"], vr["tilt.F"]])
        ours = binding.derivatives([state[k] for k in binding.state_names], [inputs[k] for k in binding.input_names])
        assert np.all(np.isfinite(ours))
        np.testing.assert_allclose(ours, fmu_rates, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose([binding.get("lift.F"), binding.get("tilt.F")], fmu_force, rtol=1e-12, atol=1e-9)
        largest_rate = max(largest_rate, float(np.max(np.abs(ours[[0, 1, 3, 4]]))))
    # not a comparison of zeros: the chamber pressures move fast at these points
    assert largest_rate > 1e7
    me.terminate()
    me.freeInstance()
