"""The excavator's hydraulics (models/excavator_hydraulics.toml) checked independently of
its components' C: the counterbalance valve holding the boom with its directional valve
centred, the accumulator's polytropic pressure-volume law along a run (with the stored oil
integrated here from the flow into it), and the slew motor's torque = eta dp D / 2 pi.
The mechanics is held by the inputs (cylinder strokes and rates, the motor's speed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from binding_support import binding_factory

from cosim.machine.hydraulics import CompiledModel
from hydrocosim_models import model_path

PATH = model_path("excavator_hydraulics")
TWO_PI = 2.0 * math.pi
H = 1e-3


@pytest.fixture(scope="module")
def excavator():
    return binding_factory(PATH)


def run(m: CompiledModel, t_end: float, record: tuple[str, ...], each=None) -> dict[str, np.ndarray]:
    n = int(round(t_end / H))
    out = {r: [m.get(r)] for r in record}
    for k in range(n):
        if each:
            each(m, k * H)
        m.do_step(k * H, H)
        for r in record:
            out[r].append(m.get(r))
    return {r: np.array(v) for r, v in out.items()}


def smooth_step(z: float) -> float:
    return 0.0 if z <= 0 else (1.0 if z >= 1 else z * z * (3 - 2 * z))


# ---------------------------------------------------------------- the counterbalance valve holds the boom
def test_counterbalance_holds_the_boom_with_the_valve_centred_and_no_supply(excavator):
    """Pump off (its source at 1.1 bar): the boom valve's land leakage drains the line between
    the valve and the counterbalance valve to tank, the boom held at v = 0 with 50 bar in its
    piston chamber (below the 60 bar setting). The counterbalance valve passes nothing: the
    chamber pressures stay, and with them the boom."""
    m = excavator(**{"pump.p": 1.1e5, "boom_A.p0": 50e5, "boom.v": 0.0})
    r = run(m, 2.0, ("boom_A.p", "boom_B.p", "boom_VA.p", "boom_cbv.Q", "boom_cbv.opening"))
    assert np.all(r["boom_cbv.opening"] == 0.0)
    assert np.max(np.abs(r["boom_cbv.Q"])) < 1e-15
    np.testing.assert_allclose(r["boom_A.p"], 50e5, rtol=1e-12)
    assert r["boom_VA.p"][-1] < 2e5  # the line has drained
    # the holding condition of counterbalance_valve.toml, at the end
    drive = (r["boom_A.p"][-1] - r["boom_VA.p"][-1]) + 4.0 * (r["boom_B.p"][-1] - r["boom_VA.p"][-1]) - 60e5
    assert drive < 0


def test_counterbalance_holds_the_boom_with_the_valve_centred_under_supply(excavator):
    """The shipped circuit at rest (200 bar supply, boom at v = 0, all spools centred): the
    boom valve's float centre vents the valve line and the pilot to tank, so the
    counterbalance valve's metering path stays shut and its check sees no forward pressure:
    no flow, the chamber pressures stay."""
    m = excavator(**{"boom.v": 0.0})
    assert m.node_pressure("supply.p") > 190e5
    r = run(m, 1.0, ("boom_A.p", "boom_VA.p", "boom_cbv.Q", "boom_cbv.opening"))
    assert np.all(r["boom_cbv.opening"] == 0.0)
    assert np.max(np.abs(r["boom_cbv.Q"])) < 1e-15
    np.testing.assert_allclose(r["boom_A.p"], 30e5, rtol=1e-12)
    assert np.all(r["boom_VA.p"] < 2e5)


def test_counterbalance_relieves_a_load_above_its_setting(excavator):
    """Piston chamber at 75 bar, above the 60 bar setting (pump off, valve centred): the
    metering path opens and lets the chamber down until p_load - p_valve is back at the setting."""
    m = excavator(**{"pump.p": 1.1e5, "boom_A.p0": 75e5, "boom.v": 0.0})
    m.evaluate()
    assert m.get("boom_cbv.opening") > 0 and m.get("boom_cbv.Q") < 0
    r = run(m, 2.0, ("boom_A.p", "boom_VA.p", "boom_cbv.opening"))
    assert np.all(np.diff(r["boom_A.p"]) <= 1e-6)
    held = r["boom_A.p"][-1] - r["boom_VA.p"][-1]
    assert 60e5 < held < 61e5
    assert r["boom_cbv.opening"][-1] < 1e-3


def test_counterbalance_pilot_pressure_opens_the_metering_path_as_its_formula(excavator):
    """Lowering needs the pilot: boom_B (the pilot) at 10 bar opens the valve on a 50 bar load,
    s_m = S(((p_load - p_valve) + psi (p_pilot - p_valve) - setting) / openingPressure)."""
    m = excavator(**{"pump.p": 1.1e5, "boom_A.p0": 50e5, "boom_B.p0": 10e5, "boom.v": 0.0})
    m.evaluate()
    p_load, p_pilot = m.get("boom_A.p"), m.get("boom_B.p")
    p_valve = m.node_pressure("boom_VA.p")
    s_m = smooth_step(((p_load - p_valve) + 4.0 * (p_pilot - p_valve) - 60e5) / 5e6)
    assert 0 < s_m < 1
    assert m.get("boom_cbv.opening") == pytest.approx(s_m, rel=1e-9)
    assert m.get("boom_cbv.Q") < 0  # oil leaves the chamber: the boom would lower


# ---------------------------------------------------------------- the accumulator's polytropic law
def test_accumulator_follows_its_polytropic_law_along_a_run(excavator):
    """The pump's setting drops from 200 to 160 bar: the accumulator gives oil back through
    its orifice. Along the run p (V0 - V_oil)^n = p0 V0^n above the precharge, with V_oil
    both the accumulator's output and the volume integrated here from the flow into the
    node acc less what its line's own oil compression takes, int V/beta dp."""
    m = excavator(**{"boom.v": 0.0})
    p0, V0, n = (
        m.get("accumulator.prechargePressure"),
        m.get("accumulator.gasVolume"),
        m.get("accumulator.polytropicIndex"),
    )
    V_line = m.get("acc.V")
    m.set("pump.p", 160e5)
    m.evaluate()  # the flows at t = 0+, after the change
    r = run(m, 0.6, ("acc.p", "acc.beta", "acc_orifice.Q", "accumulator.oilVolume", "accumulator.gasPressure"))
    p, oil = r["acc.p"], r["accumulator.oilVolume"]
    assert p[0] > 199e5 and 155e5 < p[-1] < 165e5  # discharged towards the new setting
    assert np.all(p > p0 + 1e5)  # above the precharge (and its smoothed corner) all along
    np.testing.assert_array_equal(r["accumulator.gasPressure"], p)
    np.testing.assert_allclose(p * (V0 - oil) ** n, p0 * V0**n, rtol=1e-12)
    # the stored oil from the flow into the node (trapezoids on the 1 ms steps)
    inflow = np.concatenate([[0.0], np.cumsum(0.5 * H * (r["acc_orifice.Q"][1:] + r["acc_orifice.Q"][:-1]))])
    compression = np.concatenate(
        [[0.0], np.cumsum(0.5 * (V_line / r["acc.beta"][1:] + V_line / r["acc.beta"][:-1]) * np.diff(p))]
    )
    oil_integrated = oil[0] + inflow - compression
    released = oil[0] - oil[-1]
    assert released > 0.5 * oil[0]
    np.testing.assert_allclose(oil_integrated, oil, rtol=0, atol=2e-3 * released)
    np.testing.assert_allclose(p * (V0 - oil_integrated) ** n, p0 * V0**n, rtol=2e-3)


# ---------------------------------------------------------------- the slew motor
@pytest.mark.parametrize("pA, pB", [(150e5, 20e5), (20e5, 90e5)])
def test_slew_motor_torque_at_zero_speed_is_eta_dp_D_over_2pi(excavator, pA, pB):
    m = excavator(**{"slew_A.p0": pA, "slew_B.p0": pB, "slew.speed": 0.0})
    D, eta = m.get("slew.displacement"), m.get("slew.mechanicalEfficiency")
    assert m.get("slew.T") == pytest.approx(eta * (pA - pB) * D / TWO_PI, rel=1e-13)
    assert m.get("slew.Q") == 0.0


def test_slew_motor_turning_draws_its_displacement_and_pays_its_friction(excavator):
    m = excavator(**{"slew_A.p0": 150e5, "slew_B.p0": 20e5, "slew.speed": 0.3})
    D, eta = m.get("slew.displacement"), m.get("slew.mechanicalEfficiency")
    m.evaluate()
    assert m.get("slew.Q") == pytest.approx(D * 0.3 / TWO_PI, rel=1e-13)
    T = eta * 130e5 * D / TWO_PI - 50.0 * math.tanh(0.3 / 0.01) - 20.0 * 0.3
    assert m.get("slew.T") == pytest.approx(T, rel=1e-13)
    # eq. 11 on the motor's ports (valve centred, no leakage there): it empties A and fills B
    for node, sign in (("slew_A", -1), ("slew_B", 1)):
        rate = m.get(f"{node}.beta") / m.get(f"{node}.volume") * (sign * m.get("slew.Q"))
        valve = m.get("slew_valve.QA" if node == "slew_A" else "slew_valve.QB")
        assert valve == 0.0
        assert m.get(f"der({node}.p)") == pytest.approx(rate, rel=1e-12)
