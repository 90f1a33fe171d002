"""The exact references themselves, against published and closed-form values."""
import math

import pytest

from fenics_fiber.verification import elastica

# Mattiasson (1981), inextensible cantilever elastica under a dead tip load, PL^2/EI = alpha
MATTIASSON = {1.0: (-0.05643, -0.30172, -0.46135), 10.0: (-0.55500, -0.81061, -1.43029)}


@pytest.mark.parametrize("alpha", sorted(MATTIASSON))
def test_shooting_reproduces_mattiasson(alpha):
    tip = elastica.inextensible_cantilever_tip(alpha)
    ux, uy, th = MATTIASSON[alpha]
    assert tip["u_x"] == pytest.approx(ux, abs=6e-6)
    assert tip["u_y"] == pytest.approx(uy, abs=6e-6)
    assert tip["theta"] == pytest.approx(th, abs=6e-6)


@pytest.mark.parametrize("ratio", [1.5, 2.5])
def test_shooting_column_matches_elliptic_integrals(ratio):
    shoot = elastica.column_tip(ratio, EA=1e12, GA=1e12, EI=1.0)
    ellip = elastica.inextensible_column_tip(ratio)
    for k in ("u_x", "u_y", "theta"):
        assert shoot[k] == pytest.approx(ellip[k], abs=1e-8)


def test_critical_load_formula():
    # slender limit -> Euler; EI/EA L^2 = 1e-4 shifts it by about -P_E/EA (GA = EA/2)
    PE = math.pi**2 * 1e-4 / 4
    P = elastica.column_critical_load(EI=1e-4)
    assert P + P**2 * (1 / 0.5 - 1) == pytest.approx(PE, rel=1e-14)
    assert P / PE - 1 == pytest.approx(-PE, rel=1e-3)
    assert elastica.column_critical_load(EA=1e12, GA=1e12, EI=1e-4) == pytest.approx(PE, rel=1e-10)


def test_toggle_reference_has_a_limit_point():
    import numpy as np
    w = np.linspace(0.01, 1.5, 40) * 0.07
    P = elastica.toggle_path(w, h=0.07)
    i = int(np.flatnonzero(np.diff(P) < 0)[0])      # first load maximum
    assert 0 < i and P[i:].min() < 0.7 * P[i]
