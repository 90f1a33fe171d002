"""Prescribed end rotation of a cantilever: pure bending into a circular arc (exact)."""
import math

import pytest


@pytest.mark.parametrize("theta", [1.0, 2 * math.pi])
def test_prescribed_rotation_bends_into_a_circular_arc(run_scene, theta):
    r = run_scene("cantilever", "load.type='end_rotation'", f"load.value={theta}",
                  "material.EI=1e-4", "solver.steps=8")
    assert r["error"] is None and r["stable"]
    tip = r["tip"]
    assert tip["theta"] == pytest.approx(theta, abs=1e-12)       # the prescribed rotation
    # a pure end moment: no axial or shear force, so an exact arc of curvature theta / L
    assert tip["u_x"] == pytest.approx(math.sin(theta) / theta - 1, abs=1e-6)
    assert tip["u_y"] == pytest.approx((1 - math.cos(theta)) / theta, abs=1e-6)
    assert r["states"][-1]["energy"] == pytest.approx(0.5 * 1e-4 * theta**2, rel=1e-6)
