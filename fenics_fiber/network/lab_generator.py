"""The Notbohm lab's 2D simulated-annealing network generator, written from its published
description (docs/making-networks.md), vectorised where the result does not change in law.

In the lab's units (a square of side `lab_size`, centred on the origin):
1. N = round(rho lx ly) nodes; 2 (NBx + NBy) of them, NBx = round(N / 2 lx), placed uniformly
   on the four edges and fixed, the rest uniform in the square;
2. target valencies 3, 4, 5, 6 drawn with probabilities 0.80, 0.10, 0.07, 0.03;
3. linking: each node in turn, for each missing link, picks uniformly one of its `candidates`
   nearest other nodes, again while the pick is saturated (at most 2000 picks);
4. length optimisation toward l_fiber: 5 rounds of 15 passes minimising sum (l - l_fiber)^2;
   round j has the step size linspace(1, 0.1, 5)[j], the swap fraction
   linspace(0.3, 0.02, 5)[j] and the skip threshold 3 (median length - l_fiber)^2. In a pass
   each node, with probability 1 - swap fraction, moves: an interior node takes a uniform
   random step (each coordinate within +- step x (1 - moves accepted / moves possible in the
   round)), kept if the energy of its fibers falls, or with probability 5% if it rises by
   less than 20%; otherwise it swaps: if the energy of its worst fiber exceeds the skip
   threshold, that fiber's far end is exchanged with a node 0.5-2 l_fiber away that it is
   not linked to, when that lowers the fiber's energy;
5. branch optimisation: 4 passes moving each interior node halfway toward the straight line
   through its most opposite pair of neighbours;
6. zero-length and repeated fibers dropped, scaled to mean segment length L_f and cropped to
   the domain (fenics_fiber.network.convert).

Our reading where the description is silent or ambiguous. Checked against the lab's output
for seed 1001 (every node at or above its target valency, no self-loop, one repeated fiber in
10,016): a node does not pick itself or a node it is already linked to, and after 2000
saturated picks it links to the last one anyway. Chosen among 20 readings of step 4 by the
statistics of 8 networks against the lab's ranges (docs/networks.md): the move-or-swap draw
is made per node in each pass (per pass, the passes' random mix makes the length scale vary
too much between seeds); the skip threshold applies to the node's worst fiber; the swap
exchanges far ends with a random fiber (j, y) of j, (i, far), (j, y) -> (i, j), (far, y), so
every degree is kept, when the worst fiber's energy falls. Moves of one independent set of
nodes (a graph colouring: no two share a fiber) are tried together, which gives each node the
energy change it would have alone; swaps come before moves in a pass; "moves possible" counts
the interior nodes times the passes of a round; the straightening fraction is 1/2. The
valencies are the lab's (VALENCY); the candidates, the lab's square and the domain come from
the scene's [network] table.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fenics_fiber.network.convert import to_network
from fenics_fiber.network.generate import adjacency, colour_classes, straighten
from fenics_fiber.network.graph import Network

RHO = 9.6                  # nodes per lab unit^2 (6 x 1.6)
L_FIBER = 0.1              # the annealing target length, lab units
VALENCY = (0.80, 0.10, 0.07, 0.03)   # probabilities of target valencies 3, 4, 5, 6
MAX_PICKS = 2000
ROUNDS, PASSES = 5, 15
STEPS = np.linspace(1.0, 0.1, ROUNDS)
SWAP_FRACTIONS = np.linspace(0.3, 0.02, ROUNDS)
UPHILL_PROBABILITY, UPHILL_LIMIT = 0.05, 0.2
SWAP_WINDOW = (0.5, 2.0)   # x l_fiber
BRANCH_PASSES, BRANCH_FRACTION = 4, 0.5


def lab_network(p) -> Network:
    """An uncut network of the scene's [network] table by the lab's algorithm."""
    rng = np.random.default_rng(p.seed)
    X, fixed = _place(rng, p.lab_size)
    targets = rng.choice(np.arange(3, 3 + len(VALENCY)), size=len(X), p=VALENCY)
    E = _link(X, targets, p.candidates, rng)
    X, E = _optimise_lengths(X, E, fixed, rng)
    classes = [c[~fixed[c]] for c in colour_classes(len(X), E)]
    for _ in range(BRANCH_PASSES):
        X = straighten(X, E, classes, BRANCH_FRACTION)
    return to_network(X, E, p.domain_size, {"generator": "lab", "lab_size": p.lab_size,
                                               "lab_nodes": len(X), "lab_fibers": len(E)})


def _place(rng, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes: fixed ones spread uniformly on the four edges, the rest uniform inside."""
    n = int(round(RHO * size * size))
    nb = int(round(n / (2 * size)))
    h = 0.5 * size
    along = rng.uniform(-h, h, size=(4, nb))
    edges = np.concatenate([np.c_[along[0], np.full(nb, -h)], np.c_[along[1], np.full(nb, h)],
                            np.c_[np.full(nb, -h), along[2]], np.c_[np.full(nb, h), along[3]]])
    inner = rng.uniform(-h, h, size=(n - 4 * nb, 2))
    fixed = np.r_[np.ones(4 * nb, bool), np.zeros(len(inner), bool)]
    return np.vstack([edges, inner]), fixed


def _link(X, targets, candidates, rng) -> np.ndarray:
    """Each node in turn picks uniformly among its `candidates` nearest other nodes until its
    valency is reached; a pick already linked to it, or saturated, is drawn again; after
    MAX_PICKS draws without a free node the last pick is linked although saturated."""
    k = min(candidates, len(X) - 1)
    _, near = cKDTree(X).query(X, k=k + 1)
    near = near[:, 1:]                         # the node itself comes first: not a candidate
    degree = np.zeros(len(X), dtype=np.int64)
    links, linked = [], set()
    picks = _uniform_picks(rng, k)
    for i in range(len(X)):
        tries = 0
        while degree[i] < targets[i]:
            tries += 1
            j = int(near[i, next(picks)])
            pair = (min(i, j), max(i, j))
            if pair in linked or (degree[j] >= targets[j] and tries < MAX_PICKS):
                continue
            tries = 0
            links.append(pair)
            linked.add(pair)
            degree[i] += 1
            degree[j] += 1
    return np.array(links, dtype=np.int64).reshape(-1, 2)


def _uniform_picks(rng, k: int, chunk: int = 65536):
    """An endless stream of uniform integers in [0, k), drawn in chunks."""
    while True:
        yield from rng.integers(0, k, size=chunk).tolist()


def _fiber_energy(X, E):
    return (np.hypot(*(X[E[:, 0]] - X[E[:, 1]]).T) - L_FIBER) ** 2


def _optimise_lengths(X, E, fixed, rng):
    """Rounds of passes in which each node either swaps or moves (module doc, step 4)."""
    X = X.copy()
    colour = np.zeros(len(X), dtype=np.int64)
    for c, cls in enumerate(colour_classes(len(X), E)):
        colour[cls] = c
    for r in range(ROUNDS):
        lengths = np.hypot(*(X[E[:, 0]] - X[E[:, 1]]).T)
        skip = 3.0 * (np.median(lengths) - L_FIBER) ** 2
        accepted, possible = 0, PASSES * int((~fixed).sum())
        for _ in range(PASSES):
            swapping = rng.random(len(X)) < SWAP_FRACTIONS[r]
            E = _swap_pass(X, E, skip, swapping, rng)
            ptr, nbr = adjacency(len(X), E)
            colour = _recolour(colour, E, ptr, nbr)
            accepted = _move_pass(X, _move_sets(ptr, nbr, fixed, colour), STEPS[r], accepted,
                                  possible, ~swapping, rng)
    return X, E


def _recolour(colour, E, ptr, nbr) -> np.ndarray:
    """A proper colouring of the graph E (CSR adjacency ptr, nbr; no fiber joins two nodes of
    one colour) from one that was proper before the last swaps: an end of each clashing
    fiber takes the smallest colour none of its neighbours has."""
    clash = E[colour[E[:, 0]] == colour[E[:, 1]]]
    if not len(clash):
        return colour
    colour = colour.copy()
    for a, b in clash.tolist():
        if colour[a] == colour[b]:
            used = set(colour[nbr[ptr[b]:ptr[b + 1]]].tolist())
            colour[b] = next(c for c in range(len(used) + 1) if c not in used)
    return colour


def _move_sets(ptr, nbr, fixed, colour) -> list:
    """Per colour (an independent set), its interior nodes, and for each of their fibers the
    owning node's position in the set and the node at the other end (CSR adjacency ptr,
    nbr)."""
    sets = []
    for c in range(colour.max() + 1):
        cls = np.flatnonzero((colour == c) & ~fixed)
        if len(cls):
            owner = np.repeat(np.arange(len(cls)), ptr[cls + 1] - ptr[cls])
            sets.append((cls, owner, np.concatenate([nbr[ptr[a]:ptr[a + 1]] for a in cls])))
    return sets


def _move_pass(X, moves, step, accepted, possible, moving, rng) -> int:
    """One move pass over the interior nodes where `moving`, set by set; returns the
    accepted count."""
    for cls, owner, idx in moves:
        size = step * max(1.0 - accepted / possible, 0.0)
        trial = X[cls] + rng.uniform(-size, size, size=(len(cls), 2))

        def energy(pos):
            d = X[idx] - pos[owner]
            return np.bincount(owner, weights=(np.hypot(d[:, 0], d[:, 1]) - L_FIBER) ** 2,
                               minlength=len(cls))
        old, new = energy(X[cls]), energy(trial)
        ok = moving[cls] & ((new < old) | ((rng.random(len(cls)) < UPHILL_PROBABILITY)
                                           & (new < (1 + UPHILL_LIMIT) * old)))
        X[cls[ok]] = trial[ok]
        accepted += int(ok.sum())
    return accepted


def _swap_pass(X, E, skip, swapping, rng) -> np.ndarray:
    """Each node where `swapping` whose worst fiber's energy exceeds the skip threshold
    exchanges that fiber's far end with a node j 0.5-2 l_fiber away that it is not linked to:
    (i, far) and (j, y) become (i, j) and (far, y), y the far end of a random fiber of j, when
    that lowers the energy of i's worst fiber (degrees are kept)."""
    E = E.copy()
    energy = _fiber_energy(X, E)
    worst = np.zeros(len(X))
    np.maximum.at(worst, E.ravel(), np.repeat(energy, 2))
    tree = cKDTree(X)
    linked = {(min(a, b), max(a, b)) for a, b in E.tolist()}
    incident = [[] for _ in range(len(X))]
    for k, (a, b) in enumerate(E.tolist()):
        incident[a].append(k)
        incident[b].append(k)
    lo, hi = SWAP_WINDOW[0] * L_FIBER, SWAP_WINDOW[1] * L_FIBER

    def other(k, node):
        return E[k, 1] if E[k, 0] == node else E[k, 0]

    def cost(a, b):
        return (np.hypot(*(X[a] - X[b])) - L_FIBER) ** 2
    for i in np.flatnonzero(swapping & (worst > skip)):
        k = max(incident[i], key=lambda f: energy[f])
        far = other(k, i)
        near = [j for j in tree.query_ball_point(X[i], hi) if j not in (i, far)
                and (min(i, j), max(i, j)) not in linked and incident[j]
                and np.hypot(*(X[j] - X[i])) >= lo]
        if not near:
            continue
        j = near[rng.integers(len(near))]
        q = incident[j][rng.integers(len(incident[j]))]
        y = other(q, j)
        e1 = cost(i, j)
        if y in (i, far) or (min(far, y), max(far, y)) in linked or e1 >= energy[k]:
            continue
        linked -= {(min(i, far), max(i, far)), (min(j, y), max(j, y))}
        linked |= {(min(i, j), max(i, j)), (min(far, y), max(far, y))}
        incident[far].remove(k)
        incident[j].remove(q)
        incident[j].append(k)
        incident[far].append(q)
        E[k], E[q] = (i, j), (far, y)
        energy[k], energy[q] = e1, cost(far, y)
    return E
