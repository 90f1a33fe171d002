"""The lab generator's initial network, in its length units: placement, target valencies,
linking in index order, clean-up and degree repair."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fenics_fiber.network.lab.rules import MAX_REDRAWS, RHO, VALENCY_EDGES, Quirks


def place(rng, size: float) -> tuple[np.ndarray, int]:
    """N = round(rho size^2) nodes of a square of side `size` centred on the origin, and the
    number of edge nodes: the first 4 round(N / (2 size)), as many uniform on each of the
    edges x = -h, x = +h, y = -h, y = +h (h = size / 2) in that order; the rest uniform in the
    square."""
    n = int(round(RHO * size * size))
    nb = int(round(n / (2 * size)))
    h = 0.5 * size
    along = rng.uniform(-h, h, size=(4, nb))
    edges = np.concatenate([np.c_[np.full(nb, -h), along[0]], np.c_[np.full(nb, h), along[1]],
                            np.c_[along[2], np.full(nb, -h)], np.c_[along[3], np.full(nb, h)]])
    return np.vstack([edges, rng.uniform(-h, h, size=(n - 4 * nb, 2))]), 4 * nb


def target_valencies(rng, n: int) -> np.ndarray:
    """One uniform per node: u < 0.8 -> 3, < 0.9 -> 4, < 0.97 -> 5, else 6."""
    return 3 + np.searchsorted(np.array(VALENCY_EDGES), rng.random(n), side="right")


def link(X, targets, candidates: int, rng, quirks: Quirks) -> tuple[list, int]:
    """Fibers (node pairs, in the order made) and the number of links made to a full node.

    Nodes in index order: node k adds (target - degree) fibers, each to one of its
    `candidates` nearest other nodes (the lab: 200) drawn uniformly, redrawn while the drawn
    node is at its own target; after MAX_REDRAWS redraws it links to the last drawn node
    anyway. Whether k and the drawn node are already linked is not checked
    (quirks.link_without_check; off: such a draw is redrawn too)."""
    k = min(candidates, len(X) - 1)
    _, near = cKDTree(X).query(X, k=k + 1)
    near = near[:, 1:].tolist()          # the node itself comes first: not a candidate
    degree = [0] * len(X)
    targets = targets.tolist()
    fibers, forced = [], 0
    draws = _uniform_stream(rng, k)
    linked = None if quirks.link_without_check else [set() for _ in range(len(X))]
    for i in range(len(X)):
        cand = near[i]
        for _ in range(targets[i] - degree[i]):
            j = cand[next(draws)]
            redraws = 0
            while (degree[j] >= targets[j] or (linked is not None and j in linked[i])) \
                    and redraws < MAX_REDRAWS:
                j = cand[next(draws)]
                redraws += 1
            forced += degree[j] >= targets[j]
            fibers.append((i, j))
            degree[i] += 1
            degree[j] += 1
            if linked is not None:
                linked[i].add(j)
                linked[j].add(i)
    return fibers, forced


def _uniform_stream(rng, k: int, chunk: int = 65536):
    """An endless stream of uniform integers in [0, k)."""
    while True:
        yield from rng.integers(0, k, size=chunk).tolist()


def clean(fibers: list, quirks: Quirks) -> list:
    """Self-loops and repeated rows dropped, the first of each kept; a pair stored in both
    orientations (i-j and j-i) is dropped entirely (quirks.reverse_pairs_dropped; off: it is
    a repeat like any other)."""
    rows = set(fibers)
    reversed_ = {f for f in rows if (f[1], f[0]) in rows} if quirks.reverse_pairs_dropped \
        else set()
    seen, kept = set(), []
    for a, b in fibers:
        key = (a, b) if quirks.reverse_pairs_dropped else (min(a, b), max(a, b))
        if a == b or (a, b) in reversed_ or key in seen:
            continue
        seen.add(key)
        kept.append((a, b))
    return kept


def repair(X, fibers: list, quirks: Quirks) -> list:
    """Fibers added for low degrees (degrees counted once, after the clean-up): a node of
    degree 1 is linked to its 2 nearest other nodes, one of degree 2 to its nearest, in
    index order, whether or not it is already linked to them (quirks.repair_duplicates; off:
    the nearest nodes it is not linked to)."""
    degree = np.bincount(np.array(fibers, dtype=np.int64).ravel(), minlength=len(X))
    low = np.flatnonzero((degree == 1) | (degree == 2))
    if not len(low):
        return []
    linked = {}
    if not quirks.repair_duplicates:
        for a, b in fibers:
            linked.setdefault(a, set()).add(b)
            linked.setdefault(b, set()).add(a)
    tree = cKDTree(X)
    added = []
    for i in low.tolist():
        want = 3 - int(degree[i])
        _, near = tree.query(X[i], k=min(len(X), 2 + want + (0 if quirks.repair_duplicates
                                                             else 8)))
        near = [j for j in near.tolist() if j != i and j not in linked.get(i, ())]
        added += [(i, j) for j in near[:want]]
    return added
