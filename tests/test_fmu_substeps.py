"""The FMU's internal step (hydraulics_c/circuit.h, the sub-step law): a doStep(h) takes
n equal RK4 sub-steps, n = max(1, ceil(h / solver.internalStep),
ceil(h |lambda| / (solver.stabilitySafety 2.78))), |lambda| the circuit's stiffness bound.

- The jib (cap 1 ms, bound ~1.3e3 1/s): a 1 ms doStep is one sub-step and agrees with
  fixed 10 us sub-steps to 0.01 Pa; the sub-step count follows the law exactly (the same
  result as the equal fixed sub-steps it names), and the error against the fine run falls
  at RK4's fourth order in the sub-step as the safety factor shrinks.
- A stiff circuit (tests/circuits/stiff_lumped_pair.toml: two 1 cm3 lumped nodes joined by
  a wide orifice): RK4 at the 1 ms cap diverges; the adaptive doStep stays bounded and on a
  fine reference. Its true eigenvalue is twice the bound, which the default safety 0.5
  covers, and a safety of 0.6 limit-cycles.
- A doStep whose bound asks for more than 100000 sub-steps is refused at once with
  fmi2Error naming h, lambda and solver.stabilitySafety; the safety's range (0, 1] is
  enforced.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmu_support import DRIVES, Instance, refused_step_in_subprocess

from cosim.machine.hydraulics import CompiledModel, JibHydraulics

TESTS = Path(__file__).parent
ROOT = TESTS.parent
PAIR = TESTS / "circuits" / "stiff_lumped_pair.toml"
RK4_LIMIT = 2.78
H = 1e-3
CHAMBERS = ["lift.pA", "lift.pB", "tilt.pA", "tilt.pB"]
JIB_OUTPUTS, JIB_INPUTS = DRIVES["jib"]


@pytest.fixture(scope="module")
def jib_safety_fmu(build_fmu_factory, tmp_path_factory):
    """The jib FMU with solver.stabilitySafety exposed (the shipped one lists its interface)."""
    text = (ROOT / "models" / "jib_hydraulics.toml").read_text()
    if 'variable = "solver.stabilitySafety"' not in text:
        text += '\n[[interface]]\nname = "solver.stabilitySafety"\nvariable = "solver.stabilitySafety"\n'
    path = tmp_path_factory.mktemp("circuit") / "jib_hydraulics.toml"
    path.write_text(text)
    return build_fmu_factory(path)


@pytest.fixture(scope="module")
def pair_fmu(build_fmu_factory):
    return build_fmu_factory(PAIR)


def jib_bound() -> float:
    m = JibHydraulics()
    m.initialize()
    return m.stiffest_eigenvalue()


def run_jib(fmu, values, n=200):
    """n doSteps of 1 ms under the jib drive (valves opening at 20 and 50 ms): the chamber pressures."""
    inst = Instance(fmu).initialize({**JIB_INPUTS(0.0), **values})
    rows = []
    for k in range(n):
        inst.set_values(JIB_INPUTS(k * H))
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        rows.append(inst.get(CHAMBERS))
    inst.free()
    return np.array(rows)


@pytest.fixture(scope="module")
def jib_fine(jib_safety_fmu):
    return run_jib(jib_safety_fmu, {"solver.internalStep": 1e-5})  # 100 fixed sub-steps, far inside the bound


def sub_steps(h, lam, safety, cap=1.0):
    return max(1, math.ceil(h / cap - 1e-9), math.ceil(h * lam / (safety * RK4_LIMIT)))


# ---- the jib: one sub-step per 1 ms doStep -----------------------------------------------


def test_a_1ms_jib_step_is_one_sub_step_and_agrees_with_a_fine_fixed_step(jib_fmu, jib_fine):
    lam = jib_bound()
    assert sub_steps(H, lam, 0.5, cap=1e-3) == 1  # the shipped cap and default safety
    adaptive = run_jib(jib_fmu, {})
    err = np.max(np.abs(adaptive - jib_fine))
    # 0.01 Pa: five orders below the co-simulation's coupling error at 1 ms (~0.004 bar)
    assert err < 0.01, err
    assert np.ptp(jib_fine[:, 0]) > 1e5  # the valves move the chambers: the run is not at rest


@pytest.mark.parametrize("safety", [1.0, 0.4, 0.2, 0.12])
def test_the_sub_step_count_follows_the_law(jib_safety_fmu, safety):
    """With the cap out of the way the bound sets n; the same n equal sub-steps by the cap
    (safety 1, cap h/n, which the bound allows) give the same numbers."""
    n = sub_steps(H, jib_bound(), safety)
    by_bound = run_jib(jib_safety_fmu, {"solver.internalStep": 1.0, "solver.stabilitySafety": safety}, n=60)
    by_cap = run_jib(jib_safety_fmu, {"solver.internalStep": H / n, "solver.stabilitySafety": 1.0}, n=60)
    np.testing.assert_array_equal(by_bound, by_cap)


def test_sub_steps_are_equal_not_a_shortened_last_one(jib_safety_fmu):
    """A cap of 0.3 ms makes a 1 ms doStep ceil(3.33) = 4 equal sub-steps of 0.25 ms."""
    a = run_jib(jib_safety_fmu, {"solver.internalStep": 3e-4}, n=60)
    b = run_jib(jib_safety_fmu, {"solver.internalStep": 2.5e-4}, n=60)
    np.testing.assert_array_equal(a, b)


def test_the_error_falls_at_fourth_order_with_the_safety_factor(jib_safety_fmu, jib_fine):
    lam = jib_bound()
    safeties = (0.5, 0.4, 0.2, 0.12)
    counts = [sub_steps(H, lam, s) for s in safeties]
    assert counts == [1, 2, 3, 4]
    errors = [
        np.max(np.abs(run_jib(jib_safety_fmu, {"solver.internalStep": 1.0, "solver.stabilitySafety": s}) - jib_fine))
        for s in safeties
    ]
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    order = np.polyfit(np.log(H / np.array(counts)), np.log(errors), 1)[0]  # log error vs log sub-step
    assert 3.6 < order < 4.4, (order, errors)


# ---- a stiff circuit: the bound keeps it stable -----------------------------------------


def pair_model() -> CompiledModel:
    m = CompiledModel(PAIR)
    m.initialize()
    return m


def run_pair(fmu, values, n=50):
    inst = Instance(fmu).initialize(values)
    rows = []
    for k in range(n):
        inst.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        rows.append(inst.get(["a.p", "b.p"]))
    inst.free()
    return np.array(rows)


@pytest.fixture(scope="module")
def pair_fine(pair_fmu):
    return run_pair(pair_fmu, {"solver.stabilitySafety": 0.1})


def test_rk4_at_the_cap_diverges_on_the_stiff_pair():
    m = pair_model()
    lam = m.stiffest_eigenvalue()
    assert H * lam > 100 * RK4_LIMIT  # the cap is far beyond the stability limit
    x, u = m.state.copy(), np.zeros(len(m.input_names))
    with np.errstate(all="ignore"):
        for _ in range(10):
            k1 = m.derivatives(x, u)
            k2 = m.derivatives(x + 0.5 * H * k1, u)
            k3 = m.derivatives(x + 0.5 * H * k2, u)
            k4 = m.derivatives(x + H * k3, u)
            x = x + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e9:
                break
    # far outside [0, src.p = 100 bar] within ten steps (the flows' square roots slow the growth)
    assert not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e9, x


def test_the_adaptive_step_keeps_the_stiff_pair_stable_and_on_the_reference(pair_fmu, pair_fine):
    m = pair_model()
    lam = m.stiffest_eigenvalue()
    assert 500 < sub_steps(H, lam, 0.5, cap=1e-3) < 100000  # many sub-steps, no refusal
    adaptive = run_pair(pair_fmu, {})  # the default safety 0.5 with the 1 ms cap
    assert np.all(np.isfinite(adaptive))
    assert np.all(adaptive >= 1e4) and np.all(adaptive <= 100e5)  # between the cavitation floor and src.p
    assert np.max(np.abs(adaptive - pair_fine)) < 1.0  # Pa
    assert np.ptp(pair_fine[:, 0]) > 10e5  # a fills from 60 bar: the run is not at rest


def test_the_pair_needs_the_factor_two_of_the_default_safety(pair_fmu, pair_fine):
    """At its operating point the pair's eigenvalue is twice the bound (the node's own slope
    plus the orifice's equal cross slope): at safety 0.6 a sub-step is beyond RK4's limit for
    it and the run limit-cycles by tenths of a bar; at 0.5 it stays on the reference."""
    m = pair_model()
    lam = m.stiffest_eigenvalue()
    x, u = pair_fine[-1].copy(), np.zeros(len(m.input_names))
    f0 = m.derivatives(x, u).copy()
    jac = np.empty((2, 2))
    for i in range(2):
        xp = x.copy()
        xp[i] += 1.0
        jac[:, i] = (m.derivatives(xp, u) - f0) / 1.0
    ratio = np.max(np.abs(np.linalg.eigvals(jac))) / lam
    assert 1.9 < ratio <= 2.0, ratio
    assert np.max(np.abs(run_pair(pair_fmu, {"solver.stabilitySafety": 0.6}) - pair_fine)) > 1e4  # Pa
    assert np.max(np.abs(run_pair(pair_fmu, {"solver.stabilitySafety": 0.5}) - pair_fine)) < 1.0


# ---- bounded work and the parameter's range --------------------------------------------


def test_a_step_the_bound_splits_beyond_the_limit_is_refused_not_run(pair_fmu):
    """h = 0.1 s on the pair asks for ~1.1e5 sub-steps: refused before any sub-step with fmi2Error naming h,
    lambda, solver.stabilitySafety and the limit. In a subprocess, so a hang fails the test."""
    lam = pair_model().stiffest_eigenvalue()
    assert sub_steps(0.1, lam, 0.5) > 100000 > sub_steps(0.05, lam, 0.5)
    message = refused_step_in_subprocess(pair_fmu, 0.1)
    for part in (
        "h = 0.1 s",
        "solver.stabilitySafety 0.5",
        "|lambda| <= 1.51e+06 1/s",
        "at most 100000",
        "the lumped node",
    ):
        assert part in message, (part, message)
    inst = Instance(pair_fmu).initialize()
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.05)  # just inside: it runs
    assert all(math.isfinite(p) for p in inst.get(["a.p", "b.p"]))
    inst.free()


def test_the_safety_range_is_enforced(pair_fmu):
    inst = Instance(pair_fmu)
    v = next(v for v in inst.md.modelVariables if v.name == "solver.stabilitySafety")
    assert (float(v.start), float(v.min), float(v.max), v.causality) == (0.5, 0.0, 1.0, "parameter")
    for bad in (1.5, -0.1, math.nan):
        with pytest.raises(FMICallException):
            inst.set_values({"solver.stabilitySafety": bad})
        assert "solver.stabilitySafety" in inst.errors()[-1]
    inst.free()
    inst = Instance(pair_fmu)  # 0 is inside the variable's [0, 1] but not (0, 1]: initialization refuses it
    with pytest.raises(FMICallException):
        inst.initialize({"solver.stabilitySafety": 0.0})
    assert "solver.stabilitySafety = 0 must be in (0, 1]" in inst.errors()[-1], inst.errors()
    inst.free()
    run_pair(pair_fmu, {"solver.stabilitySafety": 1.0}, n=2)  # the upper end is allowed
