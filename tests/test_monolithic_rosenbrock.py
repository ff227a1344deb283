"""The compiled Rosenbrock integrator of the monolithic machine (cosim/stepping/monolithic_rosenbrock.c):
its Jacobian, assembled from the circuit's analytic partials, the mechanics' differences and the
chain rule between them, against forward differences of the whole coupled right-hand side
written here; the circuit LU it solves with, on matrices that need pivoting; its input checks.
Its convergence to the Radau reference: tests/test_monolithic_convergence.py."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.machine.hydraulics import CompiledModel
from cosim.stepping import monolithic as M
from cosim.stepping.monolithic_rosenbrock import CompiledRosenbrock
from hydrocosim_models import model_path


def test_circuit_lu_solves_systems_that_need_row_swaps():
    hyd = CompiledModel(model_path("jib_hydraulics"))
    ffi, lib = hyd.ffi, hyd.lib
    rng = np.random.default_rng(7)
    for n in (2, 5, 9, 23):
        for _ in range(5):
            A = rng.normal(size=(n, n))
            b = rng.normal(size=n)
            LU, x = A.copy(), b.copy()
            piv = np.zeros(n, np.intc)
            assert lib.circuit_lu_factor(n, ffi.from_buffer("double[]", LU), ffi.cast("int *", ffi.from_buffer(piv)))
            lib.circuit_lu_solve(n, ffi.from_buffer("double[]", LU), ffi.cast("int *", ffi.from_buffer(piv)),
                                 ffi.from_buffer("double[]", x))  # fmt: skip
            assert np.any(piv[1:] != np.arange(1, n)) or n == 2  # it did pivot past the first column
            np.testing.assert_allclose(A @ x, b, atol=1e-9 * np.abs(A).sum(axis=1).max())


def _moving_state(system):
    """A state off the start: every spool open (none on its kink at 0), the machine moving."""
    y = system.start()
    commands = np.array([10.0, -6.0, 8.0, 5.0])[: len(system.command_names)]
    for _ in range(100):
        y = y + 1e-5 * system.rhs(0.0, y, commands)
        M._adopt_state(system, y)
    for k, name in enumerate(system.hyd.state_names):
        if name.endswith(".spool"):
            y[2 * system.nd + k] = 0.37 if k % 2 else -0.41
    return y, commands


def test_the_assembled_jacobian_is_the_coupled_systems():
    system, _ = M.monolithic_system(model_path("excavator"))
    y, c = _moving_state(system)
    J, f_t = CompiledRosenbrock(system, M._hydraulics_handles(system.hyd), [], 1e-4).jacobian(y, 0.0, c)
    np.testing.assert_array_equal(f_t, 0.0)  # held commands: f does not move with t
    # central differences of the coupled right-hand side, step by each state's scale
    scale = np.concatenate([np.ones(2 * system.nd), system.nominal])
    D = np.empty_like(J)
    for k in range(system.n):
        d = 1e-6 * max(abs(y[k]), scale[k])
        up, down = y.copy(), y.copy()
        up[k] += d
        down[k] -= d
        D[:, k] = (system.rhs(0.0, up, c) - system.rhs(0.0, down, c)) / (2 * d)
    row_scale = np.abs(D).max(axis=1, keepdims=True) + 1e-300
    held = np.flatnonzero(np.array([0] * 2 * system.nd + [1 if abs(r).max() == 0 else 0 for r in D[2 * system.nd :]]))
    assert held.size >= 1  # the supply gallery: an algebraic slot, rate 0 at every state
    np.testing.assert_array_equal(J[held], 0.0)
    assert np.max(np.abs(J - D) / row_scale) < 1e-4
    np.testing.assert_array_equal(J[: system.nd, system.nd : 2 * system.nd], np.eye(system.nd))


def test_a_ramping_command_gives_the_time_derivative():
    """f_t = df/dc · dc/dt where the commands ramp (the circuit's command partials through the
    mechanics' d zdd/dF), against a central difference of the coupled right-hand side along the ramp."""
    system, _ = M.monolithic_system(model_path("excavator"))
    y, c = _moving_state(system)
    c = 0.6 * c  # inside the valves' command range (a saturated command has no slope)
    slope = np.array([40.0, -25.0, 30.0, 20.0])[: len(c)]  # V/s
    _, f_t = CompiledRosenbrock(system, M._hydraulics_handles(system.hyd), [], 1e-4).jacobian(y, 0.0, c, slope)
    d = 1e-4
    D = (system.rhs(0.0, y.copy(), c + d * slope) - system.rhs(0.0, y.copy(), c - d * slope)) / (2 * d)
    assert np.max(np.abs(D)) > 0  # the spools' rates move with their commands
    np.testing.assert_allclose(f_t, D, rtol=1e-5, atol=1e-6 * np.max(np.abs(D)))


@pytest.mark.parametrize("method, rtol, text", [
    ("rosenbrock", 0.5, "rosenbrock rtol 0.5 out of range (allowed: 1e-10 ≤ rtol ≤ 0.1)"),
    ("rosenbrock", 0.0, "rosenbrock rtol 0 out of range"),
    ("rk4", 1e-4, "the rk4 method takes a fixed step"),
    ("reference", 1e-4, "reference rtol 0.0001 out of range (allowed: 0 < rtol ≤ 1e-8)"),
])  # fmt: skip
def test_a_tolerance_is_checked_by_method(tmp_path, method, rtol, text):
    out = tmp_path / "out"
    with pytest.raises(CosimError, match=text.replace("(", r"\(").replace(")", r"\)")):
        M.run_monolithic(method=method, rtol=rtol, duration=0.01, plots=False, progress=False, output_dir=out)
    assert not out.exists()


def test_the_cli_runs_it_and_refuses_rtol_for_a_fixed_step(tmp_path, capsys):
    from cosim.cli.main import main

    out = tmp_path / "run"
    args = ["run", "--coupling", "monolithic", "--method", "rosenbrock", "--rtol", "1e-4", "--duration", "0.2"]
    assert main([*args, "--no-plots", "--no-progress", "-o", str(out)]) == 0
    assert "monolithic rosenbrock (RODAS3, rtol 0.0001)" in capsys.readouterr().out
    assert (out / "results.csv").is_file()
    refused = tmp_path / "refused"
    assert main(["run", "--coupling", "monolithic", "--rtol", "1e-4", "--no-progress", "-o", str(refused)]) == 2
    assert "--rtol does nothing in --coupling monolithic with --method rk4" in capsys.readouterr().err
    assert not refused.exists()


def test_a_state_out_of_range_stops_the_run_by_name_with_the_rows_before_it():
    """Every valve held open drives the boom to its end stop, where its chamber passes relief +
    margin (the co-simulation stops there too): the run stops at the first step that ends out of
    range, names the state and its value, and keeps the rows before that step."""
    from cosim.machine.inputs import Commands, Step

    commands = Commands(
        {
            "boom_valve.u": Step(10.0, 0.05),
            "arm_valve.u": Step(-6.0, 0.1),
            "bucket_valve.u": Step(8.0, 0.1),
            "slew_valve.u": Step(5.0, 0.05),
        }
    )
    r = M.run_monolithic(
        model_path("excavator"),
        inputs=commands,
        duration=5.0,
        method="rosenbrock",
        rtol=1e-4,
        plots=False,
        progress=False,
    )
    assert r.error is not None and r.error.variable == "boom_A.p"
    assert r.error.value > 310e5
    assert "boom_A.p = 3" in r.summary["stopped"] and "bar is outside [0, 310] bar" in r.summary["stopped"]
    assert 3.0 < r.error.time < 5.0 and r.time[-1] <= r.error.time
    assert np.all(r["boom_A.p"] <= 310e5)  # no row past the bound is kept
    assert r.summary["rosenbrock_stats"]["accepted_steps"] > 0


@pytest.mark.parametrize("method", ["rk4", "rosenbrock"])
def test_the_compiled_loop_is_built_before_the_runs_clock_starts(monkeypatch, method):
    """A first run compiles its C loop: that belongs to the set-up, not to the wall time and the
    real-time factor its summary reports (the clock starts as the integration does)."""
    from cosim.stepping import compiled
    from cosim.stepping.monolithic_rosenbrock import SOURCE as ROSENBROCK_SOURCE

    source = {"rk4": M.RK4_SOURCE, "rosenbrock": ROSENBROCK_SOURCE}[method]
    events: list[str] = []
    real_library, real_integrate = compiled.compiled_library, M._integrate

    def library(path, *args, **kwargs):
        if path == source:
            events.append("built")
        return real_library(path, *args, **kwargs)

    def integrate(*args, **kwargs):
        events.append("clock")
        return real_integrate(*args, **kwargs)

    monkeypatch.setattr(M, "compiled_library", library)
    monkeypatch.setattr(M, "_integrate", integrate)
    M.run_monolithic(duration=0.02, step=1e-3, method=method, plots=False, progress=False)
    assert events and events[0] == "built", events


def test_monolithic_rk4_counts_the_evaluations_its_c_loop_makes():
    """The summary's rhs_evaluations is the run's work: RK4's four per step (the fourth is the
    next step's first stage, whose outputs are the row) and one at the start of the loop, plus
    the start row's own; no second evaluation per recorded row."""
    r = M.run_monolithic(duration=0.02, step=1e-3, method="rk4", plots=False, progress=False)
    assert r.summary["rhs_evaluations"] == 1 + (1 + 4 * 20)
