"""In singular-perturbation mode the supply-node pressure of the monolithic run is the
root of the node's flow balance ΣQ(p) = 0 at every output point.

The balance is evaluated independently of the root solver, through the binding's
LUMPED evaluation of the same node: with supply.method = 0 the C model returns
der(supply.p) = β_e(p)/V · ΣQ(p) (seed 001 eq. 11 with dV/dt = 0), so
ΣQ(p) = der(supply.p) · V / β_e(p), with β_e from the binding's bulk_modulus. At
each recorded row we check |ΣQ(p_s)| against the pump flow scale and that ΣQ
changes sign across p_s (ΣQ is decreasing in p), so p_s is the root, not just a
point of small imbalance."""

from __future__ import annotations

import numpy as np

from cosim.machine.hydraulics import JibHydraulics
from cosim.machine.inputs import step_input
from cosim.stepping.monolithic import monolithic_system, run_monolithic


def test_supply_pressure_is_the_flow_balance_root_at_every_output_point():
    r = run_monolithic(
        method="rk4", step=1e-3, duration=0.6, inputs=step_input("lift.u", 10.0, 0.05), plots=False, progress=False
    )
    assert r.error is None
    system, _ = monolithic_system()
    system.start()
    assert system.hyd.get("supply.method") == 1  # the default circuit is the SP one

    lumped = JibHydraulics()
    lumped.set_many(system.slave.start_values)
    lumped.set_many({k: v for k, v in system.cs.initial_parameters.items()})
    lumped.set("supply.method", 0)
    volume = lumped.get("supply.V")
    states, inputs = lumped.state_names, lumped.input_names
    columns = {
        "lift.x": "lift.stroke",
        "lift.v": "lift.strokeRate",
        "tilt.x": "tilt.stroke",
        "tilt.v": "tilt.strokeRate",
        "lift.u": "lift.u",
        "tilt.u": "tilt.u",
    }

    def net_inflow(row, p_s):
        x = np.array([r[s][row] for s in states])
        x[states.index("supply.p")] = p_s
        u = [r[columns[n]][row] for n in inputs]
        rate = lumped.derivatives(x, u)[states.index("supply.p")]
        return rate * volume / lumped.bulk_modulus(p_s)

    flows = []
    for row in range(r.time.size):
        p_s = r["supply.p"][row]
        q = net_inflow(row, p_s)
        flows.append(q)
        # the root is bracketed 100 Pa either side
        assert net_inflow(row, p_s - 100.0) > 0 > net_inflow(row, p_s + 100.0), row
    flows = np.abs(flows)
    # the lift cylinder draws up to ~1e-4 m3/s through the node. The recorded supply.p is
    # the node's state slot, which the monolithic integrator carries with the root's time
    # derivative (hydraulics_c/circuit.h): it holds the balance to the integration accuracy,
    # 1e-7 of that flow, while every flow is computed at the exact root
    pump_scale = 2e-3 * np.max(np.abs(r["lift.strokeRate"]))
    assert pump_scale > 1e-5
    assert np.max(flows) < 1e-7 * pump_scale
    # and the node pressure really varied with the motion (the check is not at one point)
    assert np.ptp(r["supply.p"]) > 1e4
