"""Effective bulk modulus beta_e(p) of the C oil models (hydraulics_c/oil.c).

Every expected value is computed here from the formulas of docs/theory.md ("Effective
bulk modulus"), written out independently of the C code, or taken from the table there.
"""

import math

import numpy as np
import pytest

from cosim.machine.hydraulics import JibHydraulics

P_ATM = 1.01325e5
BETA_L = 1.6e9
N = 1.4
GAUGE_BAR = (5, 20, 50, 80)


def merritt(p, x0, beta_l=BETA_L, n=N):
    return 1.0 / ((1 - x0) / beta_l + x0 / (n * p))


def ifp(p, x0, beta_l=BETA_L, n=N):
    r_frac = x0 / (1 - x0)
    return (
        beta_l
        * (1 + r_frac * (P_ATM / p) ** (1 / n))
        / (1 + r_frac * beta_l * P_ATM ** (1 / n) / (n * p ** ((n + 1) / n)))
    )


def air_dissolution(p, x0, p_c, beta_l=BETA_L, n=N):
    """Notes' tangent modulus with the unsmoothed linear dissolution (valid away from the corners)."""
    e = math.exp(-(p - P_ATM) / beta_l)
    r = (P_ATM / p) ** (1 / n)
    if p <= P_ATM:
        theta, h = 1.0, 0.0
    elif p < p_c:
        theta, h = 1 - (p - P_ATM) / (p_c - P_ATM), 1 / (p_c - P_ATM)
    else:
        theta, h = 0.0, 0.0
    return ((1 - x0) * e + x0 * theta * r) / ((1 - x0) * e / beta_l + x0 * r * (theta / (n * p) + h))


@pytest.fixture(scope="module")
def model():
    return JibHydraulics()


def configure(m, model, x0, p_c=1e7, width=3e5):
    m.reset()
    m.set_many(
        {
            "oil.model": model,
            "oil.airFraction": x0,
            "oil.bulkModulus": BETA_L,
            "oil.polytropicIndex": N,
            "oil.criticalPressure": p_c,
            "oil.dissolutionWidth": width,
        }
    )


PRESSURES = [3e5, 5e5, 1.2e6, 3e6, 6e6, 9.4e6, 1.05e7, 2e7, 5e7]  # none within 1.5 bar of a corner


@pytest.mark.parametrize("x0", [0.0, 0.019, 0.0345, 0.044, 0.2])
def test_each_model_matches_its_formula(model, x0):
    for p in PRESSURES:
        configure(model, 0, x0)
        assert model.bulk_modulus(p) == BETA_L
        configure(model, 1, x0)
        assert model.bulk_modulus(p) == pytest.approx(merritt(p, x0), rel=1e-12)
        configure(model, 2, x0)
        assert model.bulk_modulus(p) == pytest.approx(ifp(p, x0), rel=1e-12)
        configure(model, 3, x0)
        assert model.bulk_modulus(p) == pytest.approx(air_dissolution(p, x0, 1e7), rel=1e-12)


# docs/theory.md table: beta_e [GPa] without dissolution, and [with] p_c = 10 MPa
NOTES_TABLE = {
    0.019: {5: (0.14, None), 20: (0.73, 0.69), 50: (1.27, 1.21), 80: (1.43, 1.38)},
    0.0345: {5: (0.08, None), 20: (0.50, 0.47), 50: (1.08, 1.01), 80: (1.31, 1.24)},
    0.044: {5: (0.06, None), 20: (0.42, 0.39), 50: (0.99, 0.91), 80: (1.25, 1.16)},
}


@pytest.mark.parametrize("x0", sorted(NOTES_TABLE))
def test_notes_table_values(model, x0):
    """The table prints two decimals; one entry (3.45 %, 50 bar, dissolving) is
    1.0046 GPa by the formula but printed 1.01 where the table was first written, hence 0.006 GPa."""
    for gauge, (free, dissolving) in NOTES_TABLE[x0].items():
        p = gauge * 1e5 + P_ATM
        configure(model, 2, x0)
        assert model.bulk_modulus(p) / 1e9 == pytest.approx(free, abs=0.006), (x0, gauge)
        if dissolving is not None:
            configure(model, 3, x0)
            assert model.bulk_modulus(p) / 1e9 == pytest.approx(dissolving, abs=0.006), (x0, gauge)


def test_merritt_is_far_too_soft_at_80_bar(model):
    configure(model, 1, 0.019)
    p = 80e5 + P_ATM
    assert model.bulk_modulus(p) / 1e9 == pytest.approx(0.43, abs=0.01)
    configure(model, 2, 0.019)
    assert model.bulk_modulus(p) / 1e9 == pytest.approx(1.43, abs=0.01)


@pytest.mark.parametrize("oil_model", [1, 2, 3])
def test_zero_air_gives_the_oil_modulus(model, oil_model):
    configure(model, oil_model, 0.0)
    for p in np.geomspace(1e4, 1e8, 25):
        assert model.bulk_modulus(p) == pytest.approx(BETA_L, rel=1e-12)


@pytest.mark.parametrize("oil_model", [1, 2, 3])
def test_more_air_is_softer_at_every_pressure(model, oil_model):
    grid = np.geomspace(2e4, 3e7, 200)
    previous = None
    for x0 in (0.0, 0.005, 0.019, 0.0345, 0.044, 0.1):
        configure(model, oil_model, x0)
        beta = model.bulk_modulus(grid)
        assert np.all(beta > 0) and np.all(beta <= BETA_L * (1 + 1e-12))
        if previous is not None:
            above_dissolution = grid > 1e7 + 1.5e5  # model 3: all air dissolved, beta = beta_l for every x0
            strict = ~above_dissolution if oil_model == 3 else np.ones_like(grid, bool)
            assert np.all(beta[strict] < previous[strict]), (oil_model, x0)
            assert np.all(beta <= previous * (1 + 1e-12))
        previous = beta


def test_dissolution_corner_is_smoothed(model):
    """Unsmoothed, beta jumps 1.38 -> 1.6 GPa at p_c; smoothed over 3 bar, beta and
    its slope vary continuously, and outside the corner the formula is exact."""
    p_c, width = 1e7, 3e5
    configure(model, 3, 0.019, p_c=p_c, width=width)
    grid = np.linspace(p_c - 3 * width, p_c + 3 * width, 6001)  # 300 Pa spacing
    beta = model.bulk_modulus(grid)
    jump_unsmoothed = air_dissolution(p_c + 1, 0.019, p_c) - air_dissolution(p_c - 1, 0.019, p_c)
    assert jump_unsmoothed > 0.1e9
    steps = np.abs(np.diff(beta))
    # a continuous curve crossing the jump over ~1000 grid cells: no cell takes more than 1 %
    assert steps.max() < 0.01 * jump_unsmoothed
    slope = np.diff(beta) / np.diff(grid)
    assert np.abs(np.diff(slope)).max() < 0.02 * np.abs(slope).max()  # slope continuous too
    assert np.all(np.diff(beta) >= -1e-6 * BETA_L)  # rises monotonically through the corner
    assert model.bulk_modulus(p_c + width) == BETA_L


def test_pressure_is_floored_before_any_power(model):
    configure(model, 3, 0.019)
    floor = model.get("oil.cavitationPressure")
    at_floor = model.bulk_modulus(floor)
    for p in (floor / 2, 0.0, -1e6, -1e300, math.nan):
        beta = model.bulk_modulus(p)
        assert math.isfinite(beta) and beta == at_floor


def test_extreme_pressure_stays_finite(model):
    for oil_model in (1, 2, 3):
        configure(model, oil_model, 0.044)
        for p in (1e9, 1e12, 1e15, 1e300):
            beta = model.bulk_modulus(p)
            # the IFP form tends to beta_l (1 + X0/(1-X0)) as p -> inf, beyond its range of use
            assert math.isfinite(beta) and 0 < beta <= BETA_L * (1 + 0.044 / 0.956) * (1 + 1e-12)


def test_hose_compliance_in_series(model):
    configure(model, 2, 0.019)
    beta_e = model.bulk_modulus(50e5)
    assert model.bulk_modulus_with_hose(beta_e, 0.3) == beta_e  # off by default
    model.set("hose.compliant", 1)
    model.set("hose.bulkModulus", 1.5e8)
    expected = 1.0 / (1.0 / beta_e + 0.3 / 1.5e8)
    assert model.bulk_modulus_with_hose(beta_e, 0.3) == pytest.approx(expected, rel=1e-14)
