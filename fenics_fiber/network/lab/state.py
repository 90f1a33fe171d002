"""The lab generator's working network: node positions, fibers as stored rows (their end
order matters), each node's rows in ascending order, and the stored lengths and energies the
length optimisation reads (which its swaps leave partly out of date)."""
from __future__ import annotations

from bisect import insort
from math import hypot

import numpy as np

from fenics_fiber.network.lab.rules import L_FIBER


class LabState:
    """Positions xs, ys (lab units); fiber rows a[r]-b[r]; rows[i] = node i's rows, ascending;
    stored_len / stored_en: each row's length and energy (l - l_fiber)^2 as last stored."""

    def __init__(self, X: np.ndarray, fibers: list, n_edge: int, size: float):
        self.xs, self.ys = X[:, 0].tolist(), X[:, 1].tolist()
        self.a = [f[0] for f in fibers]
        self.b = [f[1] for f in fibers]
        self.n_edge, self.half = n_edge, 0.5 * size
        self.rows = [[] for _ in range(len(X))]
        for r, (i, j) in enumerate(fibers):
            self.rows[i].append(r)
            self.rows[j].append(r)
        self.stored_len = [self.length(r) for r in range(len(fibers))]
        self.stored_en = [(L - L_FIBER) ** 2 for L in self.stored_len]

    @property
    def n(self) -> int:
        """The number of nodes."""
        return len(self.xs)

    def positions(self) -> np.ndarray:
        """(n, 2) node positions, lab units."""
        return np.c_[self.xs, self.ys]

    def fibers(self) -> np.ndarray:
        """(m, 2) the rows as stored."""
        return np.c_[self.a, self.b].astype(np.int64)

    def neighbours(self, i: int) -> list:
        """Node i's neighbours in the order of its rows (a repeated fiber: repeated)."""
        return [self.b[r] if self.a[r] == i else self.a[r] for r in self.rows[i]]

    def length(self, r: int) -> float:
        """Row r's length now."""
        i, j = self.a[r], self.b[r]
        return hypot(self.xs[i] - self.xs[j], self.ys[i] - self.ys[j])

    def refresh(self, r: int):
        """Row r's stored length and energy set to its geometry now."""
        L = self.length(r)
        self.stored_len[r] = L
        self.stored_en[r] = (L - L_FIBER) ** 2

    def rewire(self, r: int, i: int, j: int):
        """Row r becomes i-j (stored in that order)."""
        for node in (self.a[r], self.b[r]):
            self.rows[node].remove(r)
        self.a[r], self.b[r] = i, j
        insort(self.rows[i], r)
        insort(self.rows[j], r)

    def stale_rows(self) -> int:
        """Rows whose stored length is not their length."""
        return sum(abs(self.stored_len[r] - self.length(r)) > 1e-12
                   for r in range(len(self.a)))

    def outside(self) -> int:
        """Nodes outside the square."""
        h = self.half
        return sum(abs(x) > h or abs(y) > h for x, y in zip(self.xs, self.ys))
