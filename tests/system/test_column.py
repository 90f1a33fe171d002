"""Euler column: critical load, post-buckled elastica, and an honest stability monitor."""
import pytest

from fenics_fiber.verification import elastica


@pytest.mark.parametrize("ratio", [1.5, 2.5])
def test_critical_load_and_postbuckled_tip(run_scene, ratio):
    r = run_scene("column", f"load.ratio={ratio}")
    assert r["error"] is None and r["stable"]
    crit = r["solver"]["critical_points"]
    assert len(crit) == 1 and crit[0]["negative_eigenvalues"] == [0, 1]
    P_found = crit[0]["load"] * r["load"]["P"]
    assert abs(P_found / r["load"]["P_cr"] - 1) < 1e-4
    exact = elastica.column_tip(ratio)
    side = 1.0 if r["tip"]["u_y"] > 0 else -1.0          # either buckling direction is exact
    assert abs(r["tip"]["u_x"] - exact["u_x"]) < 1e-3
    assert abs(side * r["tip"]["u_y"] - exact["u_y"]) < 1e-3
    assert abs(side * r["tip"]["theta"] - exact["theta"]) < 1e-3
    assert r["solver"]["branch_switches"] == 1


def test_straight_state_above_critical_load_is_flagged(run_scene):
    """Without branch switching the perfect column stays straight: never reported stable."""
    r = run_scene("column", "load.ratio=1.5", "solver.branch_switching=false")
    above = [s for s in r["states"] if s["load"] * 1.5 > 1.0 + 1e-9]
    below = [s for s in r["states"] if s["load"] * 1.5 < 1.0 - 1e-9]
    assert above and below
    assert all(abs(s["tip"]["u_y"]) < 1e-9 for s in r["states"])       # it did stay straight
    assert all(s["negative_eigenvalues"] == 1 and s["stable"] is False for s in above)
    assert all(s["negative_eigenvalues"] == 0 and s["stable"] for s in below)
    assert r["stable"] is False
    assert any(e["event"] == "unstable_state" for e in r["solver"]["events"])


def test_imperfect_column_needs_no_branch_switch(run_scene):
    r = run_scene("column", "load.ratio=1.5", "load.imperfection=1e-3")
    assert r["stable"] and r["solver"]["branch_switches"] == 0
    exact = elastica.column_tip(1.5)
    assert abs(r["tip"]["theta"] - exact["theta"]) < 0.05   # close to the perfect elastica
