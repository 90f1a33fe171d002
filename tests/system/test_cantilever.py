"""Large-deflection cantilever against the elastica (P2, 2-point Gauss, 8 elements)."""
import pytest
from test_elastica_reference import MATTIASSON

from fenics_fiber.verification import elastica


@pytest.mark.parametrize("alpha", sorted(MATTIASSON))
def test_slender_cantilever_matches_mattiasson(run_scene, alpha):
    r = run_scene("cantilever", f"load.alpha={alpha}")
    assert r["error"] is None and r["stable"]
    for k, ref in zip(("u_x", "u_y", "theta"), MATTIASSON[alpha]):
        assert abs(r["tip"][k] - ref) < 1e-3, (k, r["tip"][k], ref)


def test_extensible_cantilever_matches_reissner_elastica(run_scene):
    """EI/EA L^2 = 1e-4: axial and shear strain shift the tip by ~1e-3; the FE follows them."""
    r = run_scene("cantilever", "load.alpha=10", "material.EI=1e-4")
    exact = elastica.cantilever_tip(10.0, EI=1e-4)
    slender = elastica.inextensible_cantilever_tip(10.0)
    assert abs(exact["u_y"] - slender["u_y"]) > 1e-3      # the effect is real ...
    for k in exact:                                       # ... and resolved
        assert abs(r["tip"][k] - exact[k]) < 1e-4, (k, r["tip"][k], exact[k])


def test_every_state_is_certified(run_scene):
    r = run_scene("cantilever", "load.alpha=10")
    assert len(r["states"]) >= 3
    for s in r["states"]:
        assert s["certified"] and s["stable"] and s["negative_eigenvalues"] == 0
        assert s["residual"] <= 1e-8 * max(s["residual_scale"], 1e-300) or s["residual"] < 1e-14
    assert r["solver"]["proximal_activations"] == 0      # plain Newton sufficed: not switched on
