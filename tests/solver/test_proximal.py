"""The proximal fallback's iteration (solver/proximal.py) on a stand-in with a known energy."""
from types import SimpleNamespace

import numpy as np

from fenics_fiber.solver.proximal import _proximal_round


class _DoubleWell:
    """A stand-in continuation on E(w) = w^4 / 4 - w^2 / 2 (minima at w = +-1, a maximum at
    0): solve_at solves the proximal equation w^3 - w + mu (w - anchor) = 0 by Newton from
    the anchor, and fails after 25 iterations (as a real solve that runs out) where the
    shifted curvature mu + E''(anchor) is not positive."""

    def __init__(self, w0):
        self.x = SimpleNamespace(array=np.array([w0]))
        self.problem = SimpleNamespace(mu=0.0, anchor=SimpleNamespace(array=np.array([w0])))
        self.failed = 0

    def solve_at(self, lam):
        a, mu = self.problem.anchor.array[0], self.problem.mu
        if mu + 3 * a * a - 1 <= 0:
            self.failed += 1
            self.x.array[:] = np.nan
            return False, 25
        w = a
        for k in range(1, 50):
            dw = -(w ** 3 - w + mu * (w - a)) / (3 * w * w - 1 + mu)
            w += dw
            if abs(dw) < 1e-15:
                break
        self.x.array[:] = w
        return True, k


def test_a_failed_inner_solve_raises_the_floor():
    """From just beside the maximum, with a floor far below the curvature there (as at the
    start of a snap, where the lowest eigenvalue is ~0): mu falls until an inner solve
    fails, and then stays at least twice that mu. Two solves fail on the way to the
    minimum (at mu 0.375 and 0.9375; the floor ends at 1.875); letting mu fall back below
    a failed one failed five times here."""
    cont = _DoubleWell(1e-3)
    ok, iterations, mu, floor = _proximal_round(cont, 0.0, 1.5, 1e-6, 1.0)
    assert ok and abs(cont.x.array[0] - 1.0) < 1e-5
    assert cont.failed == 2 and floor == 2 * 0.9375 and mu >= floor
