"""Monolithic RK4 / trapezoidal and the co-simulation converge to the same reference
(the monolithic solve_ivp Radau solution at rtol 1e-9) as the step shrinks, at the
order each integrator should have.

Observed on the crane, 0.4 s with the lift valve stepped to 10 V at 0.05 s (pressure
error, max over both cylinders' chambers): monolithic RK4 order ≈ 4, monolithic
trapezoidal ≈ 2, co-simulation (default scheme) ≈ 2 with the FMU interpolating its
rate inputs (fmi2SetRealInputDerivatives), ≈ 1 with an FMU built without that
capability (it holds the rate over the step and evaluates the friction there)."""

from __future__ import annotations

import math
import re
import zipfile

import numpy as np
import pytest

from cosim.machine.inputs import step_input
from cosim.stepping.monolithic import run_monolithic

DURATION = 0.4
STEP_INPUT = step_input("lift.u", 10.0, 0.05)
PRESSURES = ("lift.pA", "lift.pB", "tilt.pA", "tilt.pB")
ANGLES = ("lift_joint", "tilt_joint")
GRID = 2.5e-4  # reference rows; every step below is a multiple of it


@pytest.fixture(scope="module")
def reference():
    r = run_monolithic(
        method="reference", step=GRID, duration=DURATION, inputs=STEP_INPUT, plots=False, progress=False, rtol=1e-10
    )
    assert r.error is None
    return r


def errors(result, reference):
    idx = np.rint(result.time / GRID).astype(int)
    assert np.allclose(reference.time[idx], result.time, atol=1e-12)
    ep = max(np.max(np.abs(result[p] - reference[p][idx])) for p in PRESSURES)
    ea = max(np.max(np.abs(result[a] - reference[a][idx])) for a in ANGLES)
    return ep, ea


def order(steps, errs):
    return float(np.polyfit(np.log(steps), np.log(errs), 1)[0])


def test_reference_moves_the_crane(reference):
    # the case is not trivial: the step raises the lift boom and the lift pressure moves
    assert reference["lift_joint"][-1] - reference["lift_joint"][0] > 1e-3
    assert np.ptp(reference["lift.pA"]) > 1e5


@pytest.mark.parametrize(
    "method, steps, expected, tol",
    [("rk4", (2e-3, 1e-3, 5e-4), 4.0, 0.4), ("trapezoidal", (2e-3, 1e-3, 5e-4), 2.0, 0.3)],
)
def test_monolithic_order(reference, method, steps, expected, tol):
    ep, ea = zip(
        *(
            errors(
                run_monolithic(
                    method=method, step=h, duration=DURATION, inputs=STEP_INPUT, plots=False, progress=False
                ),
                reference,
            )
            for h in steps
        )
    )
    assert all(np.diff(ep) < 0) and all(np.diff(ea) < 0)
    assert abs(order(steps, ep) - expected) < tol, (method, ep)
    assert abs(order(steps, ea) - expected) < tol, (method, ea)
    assert ep[-1] < 1e-3 * 80e5  # below 0.1 % of pump pressure at the finest step


def _held_rate_fmu(folder, build_fmu_factory):
    """The same hydraulics built from a copy of the circuit file with interpolate_inputs =
    false: an FMU with canInterpolateInputs = false, which holds the rate over each step."""
    from fmu_build.build import registered_models

    text = registered_models()["jib-hydraulics"].read_text()
    text = re.sub(r'^expose = "listed"$', 'expose = "listed"\ninterpolate_inputs = false', text, count=1, flags=re.M)
    (folder / "jib_held.toml").write_text(text)
    fmu = build_fmu_factory(folder / "jib_held.toml", preset="oil-1.9")
    with zipfile.ZipFile(fmu) as archive:
        assert 'canInterpolateInputs="false"' in archive.read("modelDescription.xml").decode()
    return fmu


@pytest.mark.parametrize(
    "scheme, interpolating, expected, jacobian",
    [
        ("gauss-seidel/extrapolate", True, 2.0, False),  # the default
        ("gauss-seidel/extrapolate", False, 1.0, False),
        ("gauss-seidel/extrapolate+1", True, 2.0, False),  # the rollback restores the FMU state, derivative resent
        # the friction's dF/dv integrated by the mechanics (docs/theory.md): the same order
        ("gauss-seidel/extrapolate", True, 2.0, True),
    ],
)
def test_cosimulation_converges_to_the_monolithic_reference(
    reference, build_fmu_factory, tmp_path, scheme, interpolating, expected, jacobian
):
    """Default scheme (gauss-seidel/extrapolate). The FMU evaluates the cylinder friction
    (and dV/dt) at its rate input; sent the rate's derivative (a = (ẋ_k+1 − ẋ_k)/H) it
    moves the rate with the mechanics and the coupling is second order; an FMU that
    cannot interpolate holds the rate, its friction lags by H/2: first order."""
    from cosim.api import run_cosim
    from cosim.multibody import load_model
    from hydrocosim_models import model_path

    model = load_model(model_path("jib_crane"))
    fmu = (
        build_fmu_factory("jib-hydraulics", preset="oil-1.9")
        if interpolating
        else _held_rate_fmu(tmp_path, build_fmu_factory)
    )
    steps = (2e-3, 1e-3, 5e-4, 2.5e-4)
    ep, ea = [], []
    for h in steps:
        r = run_cosim(
            model,
            fmu=fmu,
            macro_step=h,
            duration=DURATION,
            inputs=STEP_INPUT,
            plots=False,
            progress=False,
            scheme=scheme,
            interface_jacobian=jacobian,
        )
        assert r.error is None
        assert r.summary.get("interface_jacobian", "off") == ("on" if jacobian else "off")
        e = errors(r, reference)
        ep.append(e[0])
        ea.append(e[1])
    assert all(np.diff(ep) < 0) and all(np.diff(ea) < 0)
    assert abs(order(steps, ep) - expected) < 0.3 and abs(order(steps, ea) - expected) < 0.3, (ep, ea)
    assert ep[-1] < 0.005 * 80e5, ep
    if interpolating:
        assert ep[1] < 0.01e5, ep  # 1 ms: within 0.01 bar of the reference (docs/cosim.md table)
    assert math.isfinite(ea[-1]) and ea[-1] < 1e-4


def test_compiled_rk4_loop_equals_the_python_loop():
    # monolithic_rk4.c is the same RK4 over the same compiled evaluations as the readable
    # Python loop: the trajectories agree to rounding, also when recording every 7th step
    for every in (1, 7):
        fast = run_monolithic(
            method="rk4",
            step=1e-3,
            duration=DURATION,
            inputs=STEP_INPUT,
            plots=False,
            progress=False,
            record_every=every,
        )
        slow = run_monolithic(
            method="rk4-python",
            step=1e-3,
            duration=DURATION,
            inputs=STEP_INPUT,
            plots=False,
            progress=False,
            record_every=every,
        )
        assert fast.columns == slow.columns and fast.data.shape == slow.data.shape
        scale = np.maximum(np.max(np.abs(slow.data), axis=0), 1e-3)
        assert np.max(np.abs(fast.data - slow.data) / scale) < 1e-12


def test_rosenbrock_error_follows_its_tolerance(reference):
    """The compiled RODAS3 of the whole machine: its error against the reference falls with rtol
    (about in proportion: a tolerance-proportional controller), with fewer steps than rows at
    the loose end, and its rows lie on the output grid."""
    runs = {
        rtol: run_monolithic(
            method="rosenbrock", step=1e-3, duration=DURATION, inputs=STEP_INPUT, plots=False, progress=False, rtol=rtol
        )
        for rtol in (1e-3, 1e-4, 1e-5, 1e-6)
    }
    errs = {rtol: errors(r, reference) for rtol, r in runs.items()}
    for loose, tight in ((1e-3, 1e-4), (1e-4, 1e-5), (1e-5, 1e-6)):
        assert errs[tight][0] < errs[loose][0] / 4, errs  # pressure
        assert errs[tight][1] < errs[loose][1] / 4, errs  # angle
    assert errs[1e-6][0] < 1e3 and errs[1e-6][1] < 1e-6  # 0.01 bar, a micro-radian
    steps = {rtol: r.summary["rosenbrock_stats"]["accepted_steps"] for rtol, r in runs.items()}
    assert steps[1e-3] < steps[1e-6] and steps[1e-3] < DURATION / 1e-3 / 4, steps
    # order 3: the steps grow as rtol^(-1/3), about 2.2x per decade (the steps scale with the span)
    assert 1.3 < (steps[1e-6] / steps[1e-3]) ** (1 / 3) < 3.5, steps
    assert np.allclose(runs[1e-4].time, np.arange(len(runs[1e-4].time)) * 1e-3, atol=1e-12)
