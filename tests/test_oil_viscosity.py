"""Oil temperature: the Walther viscosity-temperature law (ASTM D341) in hydraulics_c/oil.c
and the leakage laws it feeds, against the law written here from its two data points, through
the Python binding (tests/circuits/leakage.toml: a motor at rest, a closed check valve and a
closed-centre 4/3 valve between lumped nodes, every flow then laminar leakage).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from binding_support import binding_factory

from cosim.machine.hydraulics import CompiledModel

CIRCUIT = Path(__file__).parent / "circuits" / "leakage.toml"
P = {"a": 150e5, "b": 30e5, "c": 60e5}
P_TANK = 1e5
LEAK = {"mot": 2e-12, "chk": 5e-13, "v": 1e-12}


def walther_viscosity(T: float, nu40: float = 46e-6, nu100: float = 6.8e-6) -> float:
    """ASTM D341: log10 log10(nu + 0.7) = A - B log10 T (nu in mm2/s, T in K), A and B through
    (40 C, nu40) and (100 C, nu100); returns nu in m2/s."""
    w = lambda nu: math.log10(math.log10(nu * 1e6 + 0.7))  # noqa: E731
    B = (w(nu40) - w(nu100)) / (math.log10(373.15) - math.log10(313.15))
    A = w(nu40) + B * math.log10(313.15)
    return (10.0 ** (10.0 ** (A - B * math.log10(T))) - 0.7) * 1e-6


@pytest.fixture(scope="module")
def leakage():
    return binding_factory(CIRCUIT, evaluate=True)


def leakage_flows(m: CompiledModel) -> dict[str, float]:
    return {"mot": m.get("mot.Q"), "chk": m.get("chk.Q"), "v": m.get("v.QA")}


def test_walther_law_through_its_data_points():
    """The reference written here meets its own data (a check of the test's formula) and thins
    the oil by a factor of about 7 from 40 to 100 C, as a VG 46 oil does."""
    assert walther_viscosity(313.15) == pytest.approx(46e-6, rel=1e-12)
    assert walther_viscosity(373.15) == pytest.approx(6.8e-6, rel=1e-12)
    assert walther_viscosity(273.15) > 10 * walther_viscosity(313.15) > 10 * walther_viscosity(323.15)


def test_leakage_at_40_C_is_the_given_conductance(leakage):
    """At the reference temperature (the default, 40 C) each leakage is its conductance times dp."""
    flows = leakage_flows(leakage())
    assert flows["mot"] == LEAK["mot"] * (P["a"] - P["b"])  # the factor is exactly 1 there
    assert flows["chk"] == pytest.approx(LEAK["chk"] * (P["b"] - P["a"]), rel=1e-15)
    assert flows["v"] == pytest.approx(LEAK["v"] * (P["a"] - P["c"]) - LEAK["v"] * (P["c"] - P_TANK), rel=1e-13)


@pytest.mark.parametrize("celsius", [0.0, 80.0, 100.0])
def test_leakage_scales_with_the_viscosity_law(leakage, celsius):
    """At another temperature every laminar leakage is its 40 C value times nu(40 C)/nu(T), the
    Walther law's closed form (Hagen-Poiseuille: Q = dp / (rho nu R), the density constant)."""
    T = 273.15 + celsius
    scale = walther_viscosity(313.15) / walther_viscosity(T)
    cold, warm = leakage_flows(leakage()), leakage_flows(leakage(**{"oil.temperature": T}))
    for name in LEAK:
        assert warm[name] == pytest.approx(scale * cold[name], rel=1e-10), name
    assert (scale > 1.0) == (celsius > 40.0)


def test_viscosity_law_with_another_oil(leakage):
    """The oil's two data points are parameters: a VG 32 oil (32 and 5.4 mm2/s) at 60 C."""
    oil = {"oil.viscosity40": 32e-6, "oil.viscosity100": 5.4e-6}
    scale = walther_viscosity(313.15, 32e-6, 5.4e-6) / walther_viscosity(333.15, 32e-6, 5.4e-6)
    cold, warm = leakage_flows(leakage(**oil)), leakage_flows(leakage(**oil, **{"oil.temperature": 333.15}))
    for name in LEAK:
        assert warm[name] == pytest.approx(scale * cold[name], rel=1e-10), name


def test_an_oil_that_thickens_when_warm_is_refused(leakage):
    with pytest.raises(Exception, match="oil.viscosity100"):
        leakage(**{"oil.viscosity40": 10e-6, "oil.viscosity100": 20e-6})
