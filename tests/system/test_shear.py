"""Linear Timoshenko cantilever: tip deflection PL^3/(3EI) + PL/(GA)."""
import pytest

from fenics_fiber.verification.elastica import timoshenko_tip_deflection


@pytest.mark.parametrize("EI,GA", [(1e-4, 0.5), (1e-2, 0.05), (0.1, 0.01)])
def test_linear_timoshenko_tip(run_scene, EI, GA):
    r = run_scene("cantilever", "model.kinematics='linear'", f"material.EI={EI}",
                  f"material.GA={GA}", "load.alpha=1.0")
    P = 1.0 * EI
    exact = timoshenko_tip_deflection(P, 1.0, EI, GA)
    assert abs(-r["tip"]["u_y"] - exact) / exact < 1e-6
    assert r["tip"]["u_x"] == pytest.approx(0.0, abs=1e-12)
    if GA * 1.0 < 10 * 3 * EI:                          # shear is a visible share of the answer
        assert P / GA / exact > 0.01
