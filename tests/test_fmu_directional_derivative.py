"""fmi2GetDirectionalDerivative of built circuit FMUs through fmpy (Model Exchange),
against central finite differences of fmi2GetDerivatives and the outputs, and the
modelDescription's claims about it (the capability flag, ModelStructure).

The differences and their tolerance are those of tests/test_jacobians.py (steps on each
known's scale, Richardson estimate of the truncation error, rounding and the
singular-perturbation root's noise); the rate slot of a node on singular perturbation is
checked as there, its root's curvature included.
"""

from __future__ import annotations

import ctypes
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Model
from fmpy.validation import validate_fmu as fmpy_validate
from fmu_support import Instance
from test_jacobians import (
    ALL,
    EPS,
    REL_STEP,
    ROOT_NOISE,
    ROW_FLOOR,
    RTOL,
    SCALE_BY_UNIT,
    all_point,
    machine_point,
    root_slopes,
)

from cosim.machine.hydraulics import CompiledModel

JIB_ALGEBRAIC = "supply"


class MEPoint:
    """A Model Exchange instance in continuous-time mode, evaluated at (x, u)."""

    def __init__(self, fmu):
        self.inst = Instance(fmu, kind="me")
        self.inst.initialize()
        self.fmu: FMU2Model = self.inst.fmu
        self.fmu.enterContinuousTimeMode()
        md = self.inst.md
        self.md = md
        self.derivatives = [u.variable for u in md.derivatives]
        self.states = [d.derivative for d in self.derivatives]
        self.outputs = [u.variable for u in md.outputs]
        self.inputs = [v for v in md.modelVariables if v.causality == "input"]
        self.unknowns = [v.valueReference for v in self.derivatives + self.outputs]
        self.knowns = [v.valueReference for v in self.states + self.inputs]
        self.unknown_names = [v.name for v in self.derivatives + self.outputs]
        self.known_names = [v.name for v in self.states + self.inputs]
        self.scales = np.array([SCALE_BY_UNIT[v.unit or "1"] for v in self.states + self.inputs])

    def set(self, z):
        n = len(self.states)
        self.fmu.setContinuousStates((n * ctypes.c_double)(*z[:n]), n)
        self.fmu.setReal([v.valueReference for v in self.inputs], list(z[n:]))

    def evaluate(self, z):
        """fmi2GetDerivatives (state vector order = ModelStructure Derivatives), then the outputs."""
        self.set(z)
        n = len(self.states)
        dx = (n * ctypes.c_double)()
        self.fmu.getDerivatives(dx, n)
        return np.concatenate([np.array(dx[:]), self.fmu.getReal([v.valueReference for v in self.outputs])])

    def jacobian(self, z):
        self.set(z)
        J = np.empty((len(self.unknowns), len(self.knowns)))
        for k in range(len(self.knowns)):
            J[:, k] = self.fmu.getDirectionalDerivative(self.unknowns, [self.knowns[k]], [1.0])
        return J

    def central(self, z, h):
        cols = []
        for k in range(len(z)):
            zp, zm = z.copy(), z.copy()
            zp[k] += h[k]
            zm[k] -= h[k]
            cols.append((self.evaluate(zp) - self.evaluate(zm)) / (2.0 * h[k]))
        return np.array(cols).T


def compare(me: MEPoint, z, root_slopes=None, what=""):
    J = me.jacobian(z)
    h = REL_STEP * me.scales
    f0 = me.evaluate(z)
    D1, D2 = me.central(z, h), me.central(z, h / 2.0)
    richardson = np.abs(D1 - D2)
    row_max = np.max(np.abs(J) * me.scales, axis=1, keepdims=True)
    noise = 100.0 * EPS * np.abs(f0)[:, None] / (h / 2.0)
    if root_slopes is not None:
        noise = noise + np.abs(root_slopes).sum(axis=1, keepdims=True) * ROOT_NOISE / (h / 2.0)
    allowed = RTOL * np.abs(D2) + ROW_FLOOR * row_max / me.scales + 4.0 * richardson + noise
    bad = [
        (me.unknown_names[i], me.known_names[k], J[i, k], D2[i, k])
        for i in range(len(J))
        for k in range(len(z))
        if not abs(J[i, k] - D2[i, k]) <= allowed[i, k]
    ]
    assert not bad, f"{what}: " + "; ".join(f"{a} by {b}: {c:.6g} vs FD {d:.6g}" for a, b, c, d in bad[:8])
    return J


def model_structure(fmu):
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    return root


@pytest.fixture(scope="module")
def all_fmu(build_fmu_factory):
    return build_fmu_factory(ALL)


def test_every_component_through_fmpy(all_fmu):
    me = MEPoint(all_fmu)
    try:
        rng = np.random.default_rng(11)
        for regime in [
            "generic",
            "check_valve",
            "relief",
            "accumulator",
            "end_stops",
            "counterbalance",
            "counterbalance_check",
            "low_pressure",
            "centre_and_stiction",
        ]:
            x, u = all_point(rng, regime)
            compare(me, np.concatenate([x, u]), what=f"{regime} point")
        # a seed over several knowns at once is the same linear combination
        z = np.concatenate(all_point(rng, "generic"))
        J = me.jacobian(z)
        seed = rng.normal(size=len(me.knowns))
        combined = me.fmu.getDirectionalDerivative(me.unknowns, me.knowns, list(seed))
        np.testing.assert_allclose(combined, J @ seed, rtol=1e-12, atol=1e-12 * np.abs(J).dot(np.abs(seed)).max())
        assert not me.inst.errors()
    finally:
        me.inst.free()


def test_jib_fmu_through_fmpy(jib_fmu):
    """The jib circuit, its supply on singular perturbation (the roots' sensitivities)."""
    binding = CompiledModel("jib-hydraulics")
    binding.initialize()
    me = MEPoint(jib_fmu)
    try:
        assert me.known_names == binding.state_names + binding.input_names
        rng = np.random.default_rng(5)
        for i in range(6):
            x, u = machine_point(binding, rng)
            slopes = root_slopes(binding, x, u, [JIB_ALGEBRAIC])
            compare(me, np.concatenate([x, u]), root_slopes=slopes, what=f"jib point {i}")
    finally:
        me.inst.free()


@pytest.mark.parametrize("which", ["all", "jib"])
def test_model_description_declares_directional_derivatives(which, all_fmu, jib_fmu):
    """providesDirectionalDerivative on both interfaces; the derivatives and outputs
    are ModelStructure unknowns; where an unknown declares dependencies, no partial of
    the Jacobian is nonzero outside them (at random points)."""
    fmu = all_fmu if which == "all" else jib_fmu
    assert fmpy_validate(str(fmu)) == []
    root = model_structure(fmu)
    for tag in ("ModelExchange", "CoSimulation"):
        assert root.find(tag).get("providesDirectionalDerivative") == "true", tag
    me = MEPoint(fmu)
    try:
        variables = root.find("ModelVariables").findall("ScalarVariable")
        index = {v.get("name"): i + 1 for i, v in enumerate(variables)}
        declared = {}
        for section in ("Outputs", "Derivatives"):
            for unknown in root.find("ModelStructure").find(section).findall("Unknown"):
                deps = unknown.get("dependencies")
                declared[int(unknown.get("index"))] = None if deps is None else {int(d) for d in deps.split()}
        assert {index[n] for n in me.unknown_names} == set(declared)
        rng = np.random.default_rng(17)
        for _ in range(5):
            if which == "all":
                z = np.concatenate(all_point(rng, "generic"))
            else:
                binding = CompiledModel("jib-hydraulics")
                z = np.concatenate(machine_point(binding, rng))
            J = me.jacobian(z)
            for i, name in enumerate(me.unknown_names):
                deps = declared[index[name]]
                if deps is None:  # absent: depends on every known (FMI 2.0.4 2.2.8)
                    continue
                undeclared = [me.known_names[k] for k in np.nonzero(J[i])[0] if index[me.known_names[k]] not in deps]
                assert not undeclared, f"{name} has partials by {undeclared} but declares no dependency on them"
    finally:
        me.inst.free()


def test_co_simulation_outputs_by_inputs(jib_fmu):
    """Co-Simulation: d(outputs)/d(inputs) between steps, against differences of the
    outputs fmi2GetReal gives after fmi2SetReal of the inputs (no step taken)."""
    inst = Instance(jib_fmu, kind="cs").initialize()
    try:
        md = inst.md
        outputs = [u.variable for u in md.outputs]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        out_refs, in_refs = [v.valueReference for v in outputs], [v.valueReference for v in inputs]
        inst.set_values({"lift.u": 10.0, "tilt.u": -6.0})
        inst.fmu.doStep(0.0, 0.05)
        rng = np.random.default_rng(41)
        u0 = np.array(
            [
                {"m": rng.uniform(0.05, 0.45), "m/s": rng.uniform(-0.1, 0.1), "V": rng.uniform(-9, 9)}[v.unit]
                for v in inputs
            ]
        )
        h = REL_STEP * np.array([SCALE_BY_UNIT[v.unit] for v in inputs])

        def outs(u):
            inst.fmu.setReal(in_refs, list(u))
            return np.array(inst.fmu.getReal(out_refs))

        reached = set()
        for k in range(len(inputs)):
            up, um = u0.copy(), u0.copy()
            up[k] += h[k]
            um[k] -= h[k]
            fd = (outs(up) - outs(um)) / (2 * h[k])
            up[k] -= h[k] / 2
            um[k] += h[k] / 2
            fd2 = (outs(up) - outs(um)) / h[k]
            outs(u0)
            dd = np.array(inst.fmu.getDirectionalDerivative(out_refs, [in_refs[k]], [1.0]))
            allowed = RTOL * np.abs(fd2) + 4 * np.abs(fd - fd2) + 1e-8 * np.abs(dd).max() + 1e-12
            assert np.all(np.abs(dd - fd2) <= allowed), (inputs[k].name, dd, fd2)
            reached |= {(outputs[i].name, inputs[k].name) for i in np.nonzero(dd)[0]}
        assert {("lift.F", "lift.v"), ("tilt.F", "tilt.v")} <= reached, reached
        assert not inst.errors()
    finally:
        inst.free()
