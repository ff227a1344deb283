"""The jib crane as a circuit file reproduces the hand-written jib FMU it replaced.

tests/data/jib_regression.npz is a REGRESSION RECORD of the previous implementation
(hydraulics_c/jib_*.c at commit b74240e, removed since; scripts/record_jib_regression.py):
every doStep of two crane co-simulations (the default `cosim run` and a lift/tilt
reversal) with the inputs and input derivatives the master sent, and every Real output
and local after each 10th step. Replaying those inputs into the FMU built from
models/jib_hydraulics.toml must give the same outputs to 1e-9 relative: the circuit
runtime walks the same component equations in the same order. The record was made with
fixed 0.25 ms RK4 sub-steps; the replay sets that as the cap solver.internalStep, which the
circuit's stiffness bound allows, so the adaptive step law takes the same four sub-steps.
"""

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

RECORD = __import__("pathlib").Path(__file__).parent / "data" / "jib_regression.npz"
# Solver diagnostics, not physics: the Newton iteration count depends on warm starts.
NOT_COMPARED = {"supply.iterations"}
# The recorded implementation's sub-step: 4 per 1 ms doStep (circuit.h, the sub-step law).
RECORDED_STEPPING = {"solver.internalStep": 2.5e-4}


def replay(fmu_path, data, run):
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(fmu_path)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="regression",
    )
    fmu.instantiate()
    try:
        params = {**dict(zip(data[f"{run}_param_names"], data[f"{run}_param_values"])), **RECORDED_STEPPING}
        fmu.setReal([vr[n] for n in params], list(params.values()))
        inputs = [vr[n] for n in data[f"{run}_input_names"]]
        derivs = [vr[n] for n in data[f"{run}_derivative_names"]]
        outputs = [vr[n] for n in data[f"{run}_output_names"]]
        u, du = data[f"{run}_inputs"], data[f"{run}_derivatives"]
        t, h = data[f"{run}_t"], data[f"{run}_h"]
        every = int(data[f"{run}_output_every"])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal(inputs, list(u[0]))
        fmu.exitInitializationMode()
        got = []
        for k in range(len(t)):
            fmu.setReal(inputs, list(u[k]))
            if derivs:
                fmu.setRealInputDerivatives(derivs, [1] * len(derivs), list(du[k]))
            fmu.doStep(currentCommunicationPoint=t[k], communicationStepSize=h[k])
            if (k + 1) % every == 0:
                got.append(fmu.getReal(outputs))
        return np.array(got)
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.parametrize("run", ["default", "reversal"])
def test_circuit_file_jib_reproduces_the_hand_written_fmu(build_fmu_factory, run):
    data = np.load(RECORD)
    fmu = build_fmu_factory("jib-hydraulics")
    got = replay(fmu, data, run)
    want = data[f"{run}_outputs"]
    names = list(data[f"{run}_output_names"])
    assert got.shape == want.shape
    moving = 0
    for j, name in enumerate(names):
        if name in NOT_COMPARED:
            continue
        scale = np.max(np.abs(want[:, j]))
        err = np.max(np.abs(got[:, j] - want[:, j]))
        assert err <= 1e-9 * max(scale, 1e-300) or (scale == 0.0 and err == 0.0), (name, err, scale)
        moving += np.ptp(want[:, j]) > 0
    assert moving > 20  # the runs exercise the circuit: most outputs change
