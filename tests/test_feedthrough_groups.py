"""The interface Jacobian reads D = dF/dv in one directional-derivative call per run of
actuators the ModelStructure dependencies keep apart (cosim/fmi/feedthrough.py): the runs, and
the same numbers, bit for bit, as one call per actuator (scripts/bench_feedthrough.py
measures the cost)."""

from __future__ import annotations

import numpy as np

from cosim.fmi.feedthrough import feedthrough_groups
from cosim.fmi.slaves import make_slave


def test_runs_follow_the_dependencies():
    deps = {"a.F": {"a.v", "a.x"}, "b.F": {"b.v"}, "c.F": {"c.v", "a.v"}, "d.F": {"d.v"}, "e.F": None}
    outs, ins = ["a.F", "b.F", "c.F", "d.F"], ["a.v", "b.v", "c.v", "d.v"]
    assert feedthrough_groups(outs, ins, deps) == [2, 2]  # c.F reads a.v: a new run at c
    assert feedthrough_groups(["a.F", "b.F", "d.F"], ["a.v", "b.v", "d.v"], deps) == [3]
    # an output without declared dependencies depends on every known: alone
    assert feedthrough_groups(["a.F", "e.F", "b.F"], ["a.v", "e.v", "b.v"], deps) == [1, 1, 1]
    # the same rate twice: its seed would count twice
    assert feedthrough_groups(["a.F", "b.F"], ["a.v", "a.v"], deps) == [1, 1]
    assert feedthrough_groups([], [], deps) == []


def test_one_call_reads_what_one_call_per_actuator_reads(jib_fmu):
    slaves = {}
    for batched in (False, True):
        s = make_slave(jib_fmu, instance_name=f"ft{int(batched)}")
        s.bind(inputs=["lift.x", "lift.v", "tilt.x", "tilt.v", "lift.u"], outputs=["lift.F", "tilt.F"])
        s.bind_feedthrough(["lift.F", "tilt.F"], ["lift.v", "tilt.v"], batched=batched)
        s.initialize(0.0)
        slaves[batched] = s
    assert [len(s._args_ft) for s in slaves.values()] == [2, 1]  # the jib's forces are independent
    try:
        for k in range(10):
            for s in slaves.values():
                s.inputs[:] = 0.25, 0.02 * np.sin(k), 0.25, -0.01, 5.0
                s.set_inputs()
                s.do_step(k * 1e-3, 1e-3)
                s.get_feedthrough()
            assert np.all(slaves[True].feedthrough != 0.0)
            assert np.array_equal(slaves[False].feedthrough, slaves[True].feedthrough), k
    finally:
        for s in slaves.values():
            s.close()
