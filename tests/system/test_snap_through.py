"""Shallow clamped toggle frame through its limit point under apex displacement control,
against the independent shooting solution of the Reissner equations."""
import numpy as np

from fenics_fiber.verification import elastica


def test_toggle_follows_exact_path_through_limit_point(run_scene):
    r = run_scene("toggle")
    assert r["error"] is None
    states = r["states"][1:]
    h = 0.07
    w = np.array([s["apex"]["deflection"] * h for s in states])
    P = np.array([s["apex"]["load"] for s in states])
    exact = elastica.toggle_path(w, h=h)
    assert np.max(np.abs(P - exact)) / np.max(np.abs(exact)) < 1e-3
    i = int(np.flatnonzero(np.diff(P) < 0)[0])                # first load maximum
    assert 0 < i and P[i:].min() < 0.7 * P[i]                 # load drops: a snap-through
    assert all(s["negative_eigenvalues"] == 0 and s["certified"] for s in states)
