"""The cffi binding: variables by name from the table, one-call derivatives that
agree with the co-simulation step, presets, and the no-compiler error."""

import numpy as np
import pytest

from cosim.machine import hydraulics as binding
from cosim.machine.hydraulics import JibHydraulics
from fmu_build.table import TableError


def test_parameters_by_name_with_ranges_from_the_table():
    m = JibHydraulics()
    assert m.get("pump.p") == 80e5 and m.get("lift.areaB") == pytest.approx(1.649e-3)
    m.set("oil.airFraction", 0.02)
    assert m.get("oil.airFraction") == 0.02
    with pytest.raises(TableError, match=r"oil\.airFraction.*0 … 0\.99"):
        m.set("oil.airFraction", 1.0)
    with pytest.raises(TableError, match=r"lift\.deadVolumeA.*out of range"):
        m.set("lift.deadVolumeA", -1e-5)
    with pytest.raises(TableError, match=r"unknown variable 'lift\.area'.*lift\.areaA"):
        m.get("lift.area")
    with pytest.raises(TableError, match="output"):
        m.set("lift.pA", 1e6)


def test_presets_are_the_three_seed_oils():
    m = JibHydraulics()
    for name, x0 in (("oil-1.9", 0.019), ("oil-3.45", 0.0345), ("oil-4.4", 0.044)):
        m.preset(name)
        assert m.get("oil.airFraction") == x0


def test_derivatives_agree_with_a_short_co_simulation_step():
    """(state(t+h) - state(t))/h from do_step -> derivatives() as h -> 0 (first order in h)."""
    scene = {"lift.u": 10.0, "lift.x": 0.25, "lift.v": 0.02, "tilt.u": -6.0, "tilt.x": 0.2, "lift.pA0": 30e5}
    inputs = [0.25, 0.02, 10.0, 0.2, 0.0, -6.0]
    m = JibHydraulics()
    m.set_many(scene)
    m.initialize()
    for _ in range(20):
        m.do_step(0.0, 1e-3)  # leave the start so the spools are moving
    x0 = m.state
    m.set_many({"lift.x": 0.25, "tilt.x": 0.2})
    dx = m.derivatives(x0, inputs)
    for h, tol in ((1e-6, 1e-3), (1e-7, 1e-4)):
        m.state = x0
        m.do_step(0.0, h)
        fd = (m.state - x0) / h
        for i in range(6):  # supply.p is algebraic here
            assert fd[i] == pytest.approx(dx[i], rel=tol, abs=1e-9 * max(1.0, abs(x0[i]))), (m.state_names[i], h)
    # The algebraic supply node's slot gets the root's own time derivative (implicit
    # function theorem), so a Model Exchange integrator's slot follows the root: compare
    # with the difference of two independent roots along the other states' rates.
    m.state = x0
    root0 = m.node_pressure("supply.p")
    for h, tol in ((1e-5, 1e-2), (1e-6, 1e-3)):
        m.state = x0 + h * dx
        assert (m.node_pressure("supply.p") - root0) / h == pytest.approx(dx[6], rel=tol), h
    assert abs(dx[6]) > 1e4  # the spools are opening: the root moves


def test_derivatives_write_into_a_given_buffer_and_names_are_ordered():
    m = JibHydraulics()
    m.initialize()
    assert m.state_names == ["lift.pA", "lift.pB", "lift.spool", "tilt.pA", "tilt.pB", "tilt.spool", "supply.p"]
    assert m.input_names == ["lift.x", "lift.v", "lift.u", "tilt.x", "tilt.v", "tilt.u"]
    out = np.empty(7)
    res = m.derivatives(m.state, [0.25, 0, 5.0, 0.25, 0, 0], out=out)
    assert res is out and out[2] == pytest.approx(0.5 / m.get("lift.valveTimeConstant"))
    idx = m.indices(["lift.F", "tilt.F"])
    forces = m.get_many(indices=idx)
    assert list(forces) == [m.get("lift.F"), m.get("tilt.F")]


def test_missing_compiler_is_one_clear_error(monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(binding.CompilerNotFoundError, match="CC='no-such-cc' is not an executable"):
        binding._find_compiler()
    monkeypatch.delenv("CC")
    monkeypatch.setattr(binding.shutil, "which", lambda name: None)
    with pytest.raises(binding.CompilerNotFoundError, match="no C compiler found.*binding"):
        binding._find_compiler()


def test_bad_model_state_is_reported_not_returned():
    m = JibHydraulics()
    m.initialize()
    x = m.state
    x[0] = np.nan
    with pytest.raises(binding.HydraulicsError, match=r"lift\.pA"):
        m.derivatives(x, [0.25, 0, 0, 0.25, 0, 0])
