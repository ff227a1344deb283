"""Crossover reliefs with make-up (anti-cavitation) checks on a hydraulic motor: the
composition of two relief valves line to line and two check valves from tank into each
line (tests/circuits/crossover.toml), against closed forms written here from the
relief_valve, check_valve, motor and orifice tables, and the oil balance of the lines.
Then the shipped excavator: the slew command of the circuit tutorial runs, its braking
pressure capped by the slew's crossover relief.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from binding_support import binding_factory
from scipy.optimize import brentq

from cosim.machine.hydraulics import CompiledModel

ROOT = Path(__file__).resolve().parents[1]
CIRCUIT = ROOT / "tests" / "circuits" / "crossover.toml"
TUTORIAL = ROOT / "docs" / "tutorial_own_circuit.md"
TWO_PI = 2.0 * math.pi
P_TANK = 1e5
BETA = 1.6e9  # oil.bulkModulus default (oil.model = constant)
RHO = 870.0  # oil.density default
DP_LAM = 2e5  # orifice.laminarPressureDrop default
V = 1e-4  # every node of the test circuit
D = 1e-4  # both motors' displacement [m3/rev]
LEAK = 1e-12  # motor m1's internal leakage
RELIEF = dict(crack=150e5, G=3.3e-10, width=1e5)
MAKEUP = dict(crack=2e4, opening=1e5, K=2e-6)


# ---------------------------------------------------------------- closed forms (from the tables)
def orifice_law(a: float, dp: float) -> float:
    """Q = a sign(dp) sqrt|dp|, the odd cubic laminar blend below DP_LAM (orifice.h)."""
    if abs(dp) < DP_LAM:
        return a * dp / math.sqrt(DP_LAM) * (1.25 - 0.25 * (dp / DP_LAM) ** 2)
    return math.copysign(a * math.sqrt(abs(dp)), dp)


def relief_flow(dp: float, crack=RELIEF["crack"], G=RELIEF["G"], w=RELIEF["width"]) -> float:
    """relief_valve.toml: G (dp - crack) above the corner, a quadratic over [-w/2, w/2], 0 below."""
    e = dp - crack
    if e <= -0.5 * w:
        return 0.0
    if e >= 0.5 * w:
        return G * e
    return G * (e + 0.5 * w) ** 2 / (2.0 * w)


def makeup_flow(dp: float, crack=MAKEUP["crack"], opening=MAKEUP["opening"], K=MAKEUP["K"]) -> float:
    """check_valve.toml: K S((dp - crack)/opening) f(dp), S(z) = 3z^2 - 2z^3 clamped to [0, 1]."""
    z = min(max((dp - crack) / opening, 0.0), 1.0)
    return K * z * z * (3.0 - 2.0 * z) * orifice_law(1.0, dp)


# ---------------------------------------------------------------- the binding
@pytest.fixture(scope="module")
def crossover():
    return binding_factory(CIRCUIT)


def run(m: CompiledModel, t_end: float, h: float, record: tuple[str, ...], speeds=None) -> dict[str, np.ndarray]:
    """Step to t_end; record the outputs at each step's end. speeds(t) -> {input: value}: the
    inputs follow it piecewise linearly (a continuous input, as the master gives with input
    derivatives), so the flows have no jumps between steps for the oil balance to sample."""
    m.evaluate()
    out = {r: [m.get(r)] for r in record}
    for k in range(int(round(t_end / h))):
        if speeds:
            now, then = speeds(k * h), speeds((k + 1) * h)
            m.set_many(now)
            for name, value in now.items():
                m.set_input_derivative(name, (then[name] - value) / h)
        m.do_step(k * h, h)
        m.evaluate()
        for r in record:
            out[r].append(m.get(r))
    return {r: np.array(v) for r, v in out.items()}


# ---------------------------------------------------------------- relief: the blocked motor
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_crossover_relief_caps_the_blocked_motor_at_its_setting_plus_override(crossover, direction):
    """Lines blocked, the motor driven at 1 rev/s (an overrunning load on a centred closed-centre
    valve): it pumps from its inlet line into its outlet line, which rises until the crossover
    relief recirculates the motor's flow into the inlet. At steady state the relief passes the
    motor's flow less its internal leakage, G (dp - crack) = D n - L dp, so
    dp = (D n + G crack) / (G + L), the setting plus the override; the rise does not overshoot
    (no inertia here), the other relief stays shut, and the inlet line, topped up by its
    make-up check while the outlet line's oil is compressed, ends at tank minus the check's
    cracking pressure (its flow has fallen to zero)."""
    w = direction * TWO_PI
    m = crossover(**{"m1.speed": w})
    high, low = ("b1", "a1") if direction > 0 else ("a1", "b1")
    opens, shut = ("x1_ba", "x1_ab") if direction > 0 else ("x1_ab", "x1_ba")
    r = run(m, 1.0, 1e-3, (f"{high}.p", f"{low}.p", f"{opens}.Q", f"{shut}.Q", f"mk1_{low[0]}.Q"))
    Qm, G, crack = D * abs(w) / TWO_PI, RELIEF["G"], RELIEF["crack"]
    dp_star = (Qm + G * crack) / (G + LEAK)
    assert dp_star - crack >= 0.5 * RELIEF["width"]  # on the linear part of the relief's law
    dp = r[f"{high}.p"] - r[f"{low}.p"]
    assert dp[-1] == pytest.approx(dp_star, rel=1e-6)
    assert crack < np.max(dp) <= dp_star * (1.0 + 1e-9)
    assert r[f"{opens}.Q"][-1] == pytest.approx(Qm - LEAK * dp_star, rel=1e-6)
    assert np.all(r[f"{shut}.Q"] == 0.0)
    # the make-up check worked (the outlet's compression drew the oil) and held the low line up
    assert np.max(r[f"mk1_{low[0]}.Q"]) > 1e-6
    assert np.min(r[f"{low}.p"]) >= P_TANK - MAKEUP["crack"] - MAKEUP["opening"]
    assert r[f"{low}.p"][-1] == pytest.approx(P_TANK - MAKEUP["crack"], abs=1e-3 * MAKEUP["opening"])


# ---------------------------------------------------------------- anti-cavitation: the vented motor
@pytest.mark.parametrize("speed", [0.5 * TWO_PI, TWO_PI])
def test_makeup_check_feeds_the_vented_motor_by_its_closed_form(crossover, speed):
    """Outlet vented to tank (a float centre), the motor drawing D n from its inlet line: the
    only way in is the make-up check, so at steady state its law passes the motor's flow,
    K S f(p_tank - p_A) = D n; p_A is that root, above tank minus cracking minus the full
    opening travel (the check, fully open, passes more than the motor draws). The crossover
    reliefs stay shut and the vent returns the motor's flow to tank."""
    m = crossover(**{"m2.speed": speed})
    r = run(m, 0.3, 1e-3, ("a2.p", "x2_ab.Q", "x2_ba.Q", "mk2_a.Q", "mk2_b.Q", "vent2.Q"))
    Qm = D * speed / TWO_PI
    assert makeup_flow(MAKEUP["crack"] + MAKEUP["opening"]) > Qm
    dp = brentq(lambda x: makeup_flow(x) - Qm, MAKEUP["crack"], MAKEUP["crack"] + MAKEUP["opening"], xtol=1e-9)
    assert r["a2.p"][-1] == pytest.approx(P_TANK - dp, rel=1e-7)
    assert np.min(r["a2.p"]) >= P_TANK - MAKEUP["crack"] - MAKEUP["opening"]
    assert r["mk2_a.Q"][-1] == pytest.approx(Qm, rel=1e-7)
    assert r["vent2.Q"][-1] == pytest.approx(Qm, rel=1e-7)
    for name in ("x2_ab.Q", "x2_ba.Q", "mk2_b.Q"):
        assert np.all(r[name] == 0.0), name


# ---------------------------------------------------------------- the oil balance
def test_oil_is_conserved_through_the_reliefs_and_make_up_checks(crossover):
    """Blocked lines, the motor swinging both ways (both reliefs and the make-up checks act):
    at every instant each line's compressibility takes the net inflow of its components,
    V / beta dp/dt = sum Q (the reliefs and the motor move oil between the lines, the checks
    bring it from tank); over the run the oil stored by compression, sum V / beta (p - p0),
    equals the make-up oil drawn from tank (trapezoid rule on the flows, converged: its error,
    bounded by twice its change from a doubled step, is what the comparison allows)."""
    m = crossover()
    h, t_end = 2e-4, 1.6
    flows = ("m1.Q", "x1_ab.Q", "x1_ba.Q", "mk1_a.Q", "mk1_b.Q")
    r = run(
        m,
        t_end,
        h,
        ("a1.p", "b1.p", "der(a1.p)", "der(b1.p)", *flows),
        speeds=lambda t: {"m1.speed": 1.5 * TWO_PI * math.sin(TWO_PI * t / 0.8)},
    )
    for name in ("m1.Q", "x1_ab.Q", "x1_ba.Q"):
        assert np.max(np.abs(r[name])) > 1e-6, f"{name} must act in this run"
    assert np.max(r["mk1_a.Q"] + r["mk1_b.Q"]) > 1e-6  # the make-up oil the first compression draws
    into = {
        "a1": -r["m1.Q"] + r["x1_ba.Q"] - r["x1_ab.Q"] + r["mk1_a.Q"],
        "b1": r["m1.Q"] + r["x1_ab.Q"] - r["x1_ba.Q"] + r["mk1_b.Q"],
    }
    scale = np.max(np.abs(r["m1.Q"]))
    for node, q in into.items():
        np.testing.assert_allclose(V / BETA * r[f"der({node}.p)"], q, rtol=0, atol=1e-12 * scale)
    stored = sum(V / BETA * (r[f"{n}.p"][-1] - r[f"{n}.p"][0]) for n in ("a1", "b1"))

    def drawn(step: int) -> float:  # the make-up oil by the trapezoid rule on every step-th sample
        q = (r["mk1_a.Q"] + r["mk1_b.Q"])[::step]
        return float(np.sum(0.5 * (q[1:] + q[:-1])) * h * step)

    fine, coarse = drawn(1), drawn(2)
    assert stored > 0.0 and abs(fine - coarse) < 1e-3 * fine  # the quadrature has converged
    assert stored == pytest.approx(fine, abs=2.0 * abs(fine - coarse) + 1e-6 * fine)


# ---------------------------------------------------------------- the excavator's slew
def documented_slew_command() -> list[str]:
    """The slew command of the circuit tutorial, as written there."""
    (line,) = [ln for ln in TUTORIAL.read_text().splitlines() if ln.startswith("cosim run") and "slew_valve.u" in ln]
    return line.split()


def circuit_value(component: str, key: str) -> float:
    """A value of the shipped excavator circuit file (a number or a {value, source} table)."""
    data = tomllib.loads((ROOT / "models" / "excavator_hydraulics.toml").read_text())
    (entry,) = [c for c in data["components"] if c["name"] == component]
    value = entry[key]
    return float(value["value"] if isinstance(value, dict) else value)


def test_the_documented_slew_command_runs_braking_on_the_crossover_relief(tmp_path):
    """Swinging the upper structure and centring the slew valve: the turning base drives the
    motor as a pump against the closed centre, and the crossover relief brakes it. The run
    ends (exit 0, no stop), the base turns and stops, and the braking line's pressure above
    the other line stays within the relief's setting plus its override at the largest motor
    flow, D |w|max / (2 pi) / G."""
    args = documented_slew_command()
    i = args.index("-o")
    args[i + 1] = str(tmp_path / "slew")
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", *args[1:], "--no-plots", "--no-progress"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((tmp_path / "slew" / "summary.json").read_text())
    assert summary["stopped"] is None
    data = np.genfromtxt(tmp_path / "slew" / "results.csv", delimiter=",", names=True)
    crack, G = circuit_value("slew_crossover_BA", "crackingPressure"), circuit_value("slew_crossover_BA", "conductance")
    displacement = circuit_value("slew", "displacement")
    braking = data["slew_Bp"] - data["slew_Ap"]
    override = displacement * np.max(np.abs(data["slew_jointrate"])) / TWO_PI / G
    assert crack < np.max(braking) <= crack + override
    assert np.min(data["slew_Ap"]) > 0.5e5 and np.min(data["slew_Bp"]) > 0.5e5  # no cavitation
    assert data["slew_joint"][-1] > 0.5  # rad: the base has turned
