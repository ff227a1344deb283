"""The load-sensing variable-displacement pump (hydraulics_c/components/ls_pump.toml) against
closed forms written here from its table, through the Python binding of the same C the FMU
runs (tests/circuits/ls_pump.toml: the pump feeds node p, a metering orifice leads on to the
load node ld, whose pressure is the LS signal, and an orifice leaks to tank).

- Steady state: the node balance at p, pump flow = metering flow + leak flow, with the swash
  plate at the compensators' command, solved here as one scalar root; then the regulation
  laws of each regime: p_P = p_LS + margin - band eps under the cut-off, p_P = cutoff - band eps
  when the cut-off holds it, the ideal shaft power (p_P - p_S) Q = T_lim speed on the limiter.
- The swash plate's first-order step response, eps(t) = cmd + (eps0 - cmd) exp(-t / tau).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from binding_support import binding_factory
from scipy.optimize import brentq

from cosim.machine.hydraulics import CompiledModel

CIRCUIT = Path(__file__).parent / "circuits" / "ls_pump.toml"
TWO_PI = 2.0 * math.pi
P_TANK = 1e5
RHO = 870.0  # oil.density default
DP_LAM = 2e5  # orifice.laminarPressureDrop default
PUMP = dict(D=4.5e-5, margin=20e5, cutoff=250e5, band=3e5, tau=0.03, leak=1e-12)
SPEED = 157.07963267948966  # pmp.speed start


def orifice_flow(m: CompiledModel, name: str, dp: float) -> float:
    """orifice.toml: Q = Cd A sqrt(2/rho) sign(dp) sqrt|dp|, the odd cubic laminar blend below DP_LAM."""
    a = m.get(f"{name}.dischargeCoefficient") * m.get(f"{name}.area") * math.sqrt(2.0 / RHO)
    if abs(dp) < DP_LAM:
        return a * dp / math.sqrt(DP_LAM) * (1.25 - 0.25 * (dp / DP_LAM) ** 2)
    return math.copysign(a * math.sqrt(abs(dp)), dp)


def command(p_P, p_LS, *, on=1.0, speed=SPEED, max_torque=1e6, max_power=1e9, p_S=P_TANK, c=PUMP) -> float:
    """The compensators' swash command, from ls_pump.toml: the least of the LS, cut-off and
    torque/power commands, each clamped to [0, 1]."""
    clamp = lambda z: min(max(z, 0.0), 1.0)  # noqa: E731
    ref = on * p_LS + (1.0 - on) * p_S
    eps = min(clamp((ref + c["margin"] - p_P) / c["band"]), clamp((c["cutoff"] - p_P) / c["band"]))
    if p_P > p_S:
        T_lim = min(max_torque, max_power / abs(speed)) if speed else max_torque
        eps = min(eps, clamp(TWO_PI * T_lim / (c["D"] * (p_P - p_S))))
    return eps


@pytest.fixture(scope="module")
def pump():
    return binding_factory(CIRCUIT)


def run(m: CompiledModel, t_end: float, h: float = 1e-3, record=("pmp.swash",)) -> dict[str, np.ndarray]:
    m.evaluate()
    out = {r: [m.get(r)] for r in record}
    for k in range(int(round(t_end / h))):
        m.do_step(k * h, h)
        m.evaluate()
        for r in record:
            out[r].append(m.get(r))
    return {r: np.array(v) for r, v in out.items()}


def settle(m: CompiledModel, t_max: float = 3.0) -> None:
    """Run until the pump line's pressure and the swash plate stop moving (0.1 s windows)."""
    before = (m.get("p.p"), m.get("pmp.swash"))
    for _ in range(int(round(t_max / 0.1))):
        run(m, 0.1, record=())
        now = (m.get("p.p"), m.get("pmp.swash"))
        if abs(now[0] - before[0]) < 1e-4 and abs(now[1] - before[1]) < 1e-12:
            return
        before = now
    raise AssertionError(f"no steady state within {t_max} s")


def steady_pressure(m: CompiledModel, **law) -> float:
    """The root p_P of the node balance at p with the swash plate at its command, the load
    node's pressure p_ld as the run has it: eps(p) D w / 2 pi - L (p - p_S) = meter + leak."""
    p_ld = m.get("ld.p")

    def balance(p: float) -> float:
        eps = command(p, p_ld, **law)
        pumped = eps * PUMP["D"] * law.get("speed", SPEED) / TWO_PI - PUMP["leak"] * (p - P_TANK)
        return pumped - orifice_flow(m, "meter", p - p_ld) - orifice_flow(m, "leak", p - P_TANK)

    return brentq(balance, P_TANK, PUMP["cutoff"] + PUMP["band"], xtol=1e-6)


# ---------------------------------------------------------------- steady state
@pytest.mark.parametrize("load", [50e5, 100e5, 180e5])
def test_ls_regulation_holds_the_margin_above_the_load(pump, load):
    """Under the cut-off the LS compensator holds p_P = p_LS + margin - band eps: the metering
    orifice sees the margin (less the droop) whatever the load pressure, so its flow is the
    load-independent one of LS control."""
    m = pump(**{"load.p": load})
    settle(m)
    p, p_ld, eps = m.get("p.p"), m.get("ld.p"), m.get("pmp.swash")
    assert 0.05 < eps < 0.95  # in regulation, neither stop
    assert p == pytest.approx(steady_pressure(m), rel=1e-8)
    assert p - p_ld == pytest.approx(PUMP["margin"] - PUMP["band"] * eps, rel=1e-6)
    assert m.get("meter.Q") == pytest.approx(orifice_flow(m, "meter", PUMP["margin"] - PUMP["band"] * eps), rel=1e-6)


def test_cut_off_destrokes_the_pump_to_hold_its_pressure(pump):
    """A load above cutoff - margin: the LS compensator would stroke the pump fully (p_P is
    below p_LS + margin - band), and the cut-off holds p_P = cutoff - band eps, the swash plate
    falling to what the metering and leak flows take at that pressure."""
    m = pump(**{"load.p": 240e5})
    settle(m)
    p, p_ld, eps = m.get("p.p"), m.get("ld.p"), m.get("pmp.swash")
    assert p < p_ld + PUMP["margin"] - PUMP["band"]  # the LS compensator asks for full stroke
    assert 0.05 < eps < 0.95
    assert p == pytest.approx(steady_pressure(m), rel=1e-8)
    assert p == pytest.approx(PUMP["cutoff"] - PUMP["band"] * eps, rel=1e-9)
    m_ls = pump(**{"load.p": 150e5})
    settle(m_ls)
    assert eps < m_ls.get("pmp.swash")  # the cut-off takes displacement away at the higher load


@pytest.mark.parametrize("limit", [{"max_torque": 30.0}, {"max_power": 4000.0}], ids=["torque", "power"])
def test_limiter_caps_the_shaft_power(pump, limit):
    """With a torque (or power) limit below what LS regulation would draw, the swash plate
    settles where the ideal shaft power (p_P - p_S) eps D w / 2 pi equals T_lim w,
    T_lim = min(maxTorque, maxPower / w): the torque output is the limit."""
    values = {
        "load.p": 150e5,
        "pmp.maxTorque": limit.get("max_torque", 1e6),
        "pmp.maxPower": limit.get("max_power", 1e9),
    }
    m = pump(**values)
    settle(m)
    p, eps = m.get("p.p"), m.get("pmp.swash")
    T_lim = min(values["pmp.maxTorque"], values["pmp.maxPower"] / SPEED)
    assert p - m.get("ld.p") < PUMP["margin"] - PUMP["band"] * eps - 1e4  # the limiter, not LS, holds it
    assert p == pytest.approx(steady_pressure(m, **limit), rel=1e-8)
    assert (p - P_TANK) * eps * PUMP["D"] * SPEED / TWO_PI == pytest.approx(T_lim * SPEED, rel=1e-8)
    assert m.get("pmp.T") == pytest.approx(T_lim, rel=1e-8)


def test_unloaded_pump_idles_at_standby(pump):
    """on = 0 vents the LS signal to the suction port: the pump holds p_S + margin - band eps,
    the swash plate only covering the leak (the metering orifice nearly shut)."""
    m = pump(**{"pmp.on": 0.0, "meter.area": 1e-9, "p.p0": 15e5})
    settle(m)
    p, eps = m.get("p.p"), m.get("pmp.swash")
    assert p == pytest.approx(steady_pressure(m, on=0.0), rel=1e-8)
    assert p == pytest.approx(P_TANK + PUMP["margin"] - PUMP["band"] * eps, rel=1e-9)
    assert eps < 0.02


# ---------------------------------------------------------------- swash-plate dynamics
def test_swash_plate_step_response_is_first_order(pump):
    """Shaft at rest (no flow, so the pressures settle to the load's): switching the pump on
    steps the command from 0 to 1 (p_P below p_LS + margin - band) and off again steps it to 0;
    the swash plate follows cmd + (eps0 - cmd) exp(-t / tau) each time."""
    m = pump(**{"pmp.speed": 0.0, "pmp.on": 1.0})
    h, tau = 1e-3, PUMP["tau"]
    up = run(m, 0.15, h, ("pmp.swash", "p.p", "ld.p"))
    t = np.arange(len(up["pmp.swash"])) * h
    assert all(command(p, q) == 1.0 for p, q in zip(up["p.p"], up["ld.p"]))
    np.testing.assert_allclose(up["pmp.swash"], 1.0 - np.exp(-t / tau), rtol=0, atol=1e-8)
    eps0 = up["pmp.swash"][-1]
    m.set("pmp.on", 0.0)
    down = run(m, 0.15, h, ("pmp.swash", "p.p", "ld.p"))
    assert all(command(p, q, on=0.0) == 0.0 for p, q in zip(down["p.p"], down["ld.p"]))
    np.testing.assert_allclose(down["pmp.swash"], eps0 * np.exp(-t / tau), rtol=0, atol=1e-8)


# ---------------------------------------------------------------- oil and power balance
def test_pump_line_oil_and_shaft_power_balance_along_a_transient(pump):
    """From rest through the stroking transient: at every step the pump line's compressibility
    takes the pump's flow less the metering and leak flows, V / beta dp/dt = Q - Q_meter - Q_leak,
    and the ideal shaft power is the hydraulic power delivered plus the internal leakage's,
    T w = (p_P - p_S) (Q + L (p_P - p_S))."""
    m = pump(**{"load.p": 120e5})
    r = run(m, 0.2, 1e-3, ("p.p", "der(p.p)", "p.beta", "p.volume", "pmp.Q", "pmp.T", "meter.Q", "leak.Q", "pmp.swash"))
    assert np.ptp(r["pmp.swash"]) > 0.3  # the swash plate moves
    net = r["pmp.Q"] - r["meter.Q"] - r["leak.Q"]
    scale = np.max(np.abs(r["pmp.Q"]))
    np.testing.assert_allclose(r["p.volume"] / r["p.beta"] * r["der(p.p)"], net, rtol=0, atol=1e-12 * scale)
    dp = r["p.p"] - P_TANK
    np.testing.assert_allclose(r["pmp.T"] * SPEED, dp * (r["pmp.Q"] + PUMP["leak"] * dp), rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------- an LS relief
LS_RELIEF = Path(__file__).parent / "circuits" / "ls_relief.toml"
LSR = dict(crack=120e5, G=1e-10)


def test_an_ls_relief_caps_the_signal_and_the_pump_below_its_cut_off():
    """tests/circuits/ls_relief.toml: a load of 180 bar above the LS relief's 120 bar. The LS line
    settles where the damping orifice's flow from the load is the relief's, G (p_LS - p_t - p_crack);
    the pump holds the signal plus its margin (less the droop), 60 bar below its cut-off, and the
    section's check holds the load: no flow reaches it."""
    m = CompiledModel(LS_RELIEF)
    m.initialize()
    settle(m)
    p, p_ld, p_ls, eps = m.get("p.p"), m.get("ld.p"), m.get("lsn.p"), m.get("pmp.swash")
    signal = brentq(
        lambda q: orifice_flow(m, "damp", p_ld - q) - LSR["G"] * (q - P_TANK - LSR["crack"]),
        P_TANK + LSR["crack"],
        p_ld,
        xtol=1e-6,
    )
    assert p_ls == pytest.approx(signal, rel=1e-9) and p_ls < P_TANK + LSR["crack"] + 3e5
    assert 0.0 < eps < 0.95  # the LS compensator regulates: destroked to the leak's flow
    assert p - p_ls == pytest.approx(PUMP["margin"] - PUMP["band"] * eps, rel=1e-6)
    assert p < PUMP["cutoff"] - 50e5 and p < p_ld  # the relief, not the cut-off, limits the pump
    assert abs(m.get("hold.Q")) < 1e-9  # the check holds the load
