"""The lab generator's branch optimisation: nodes visited in index order, each moved to
straighten its two most opposite fibers while some neighbours turn toward the straight
direction; accepted by a node-and-neighbours energy against stored energies (lab units)."""
from __future__ import annotations

from math import hypot

from fenics_fiber.network.lab.rules import (BRANCH_JITTER, BRANCH_PASSES, BRANCH_STEP,
                                            BRANCH_STRAIGHT_WEIGHT, BRANCH_UPHILL_LIMIT,
                                            BRANCH_UPHILL_PROBABILITY, Quirks)
from fenics_fiber.network.lab.state import LabState


def _directions(s: LabState, i: int, nbrs: list) -> list:
    """Unit vectors from node i to each neighbour ((0, 0) for a coincident one)."""
    xi, yi = s.xs[i], s.ys[i]
    out = []
    for j in nbrs:
        dx, dy = s.xs[j] - xi, s.ys[j] - yi
        L = hypot(dx, dy)
        out.append((dx / L, dy / L) if L > 0.0 else (0.0, 0.0))
    return out


def _shape(d: list) -> tuple[float, int, int, int]:
    """(energy, a, b, straight) of a node with fiber directions d (at least 2): a, b the most
    opposite pair (smallest cosine, first on ties); energy = 8 (1 + cos_ab) + (n - 2) - the
    larger of the sums of the other fibers' cosines with d_a and with d_b; straight = a or b,
    whichever has the larger sum (a on ties)."""
    n = len(d)
    best, pa, pb = 2.0, 0, 1
    for p in range(n - 1):
        xp, yp = d[p]
        for q in range(p + 1, n):
            c = xp * d[q][0] + yp * d[q][1]
            if c < best:
                best, pa, pb = c, p, q
    sa = sb = 0.0
    for k in range(n):
        if k != pa and k != pb:
            sa += d[k][0] * d[pa][0] + d[k][1] * d[pa][1]
            sb += d[k][0] * d[pb][0] + d[k][1] * d[pb][1]
    energy = BRANCH_STRAIGHT_WEIGHT * (1.0 + best) + (n - 2) - max(sa, sb)
    return energy, pa, pb, (pa if sa >= sb else pb)


def node_energy(s: LabState, i: int) -> float:
    """Node i's branch energy (0 with fewer than two fibers)."""
    nbrs = s.neighbours(i)
    return _shape(_directions(s, i, nbrs))[0] if len(nbrs) >= 2 else 0.0


def optimise_branches(s: LabState, rng, quirks: Quirks) -> int:
    """BRANCH_PASSES passes over the nodes (edge nodes too with quirks.edge_nodes_rewire).
    Node i (n >= 2 fibers) moves BRANCH_STEP along the unit sum of its most opposite pair's
    directions; its neighbours 1..n-2 in row order move BRANCH_STEP (straight direction -
    direction of the k-th other fiber), the k-th step applied to the k-th listed neighbour
    (quirks.branch_by_position; off: to that fiber's own neighbour); all with one jitter
    uniform in +-BRANCH_JITTER per coordinate. The new energy of the node and its neighbours
    is compared with their stored sum: accepted if lower, or with probability
    BRANCH_UPHILL_PROBABILITY if below BRANCH_UPHILL_LIMIT x it. On acceptance the node's and
    neighbours' stored energies are refreshed, the second ring's not (quirks.
    stale_second_ring; off: theirs too). Returns the accepted count."""
    stored = [node_energy(s, i) for i in range(s.n)]
    xs, ys = s.xs, s.ys
    first = 0 if quirks.edge_nodes_rewire else s.n_edge
    keep_inside = not quirks.nodes_leave_square
    accepted = 0
    for _ in range(BRANCH_PASSES):
        u = rng.random((s.n, 3)).tolist()
        for i in range(first, s.n):
            nbrs = s.neighbours(i)
            n = len(nbrs)
            if n < 2:
                continue
            d = _directions(s, i, nbrs)
            _, pa, pb, st = _shape(d)
            jx, jy = BRANCH_JITTER * (2 * u[i][0] - 1), BRANCH_JITTER * (2 * u[i][1] - 1)
            mx, my = d[pa][0] + d[pb][0], d[pa][1] + d[pb][1]
            m = hypot(mx, my)
            moves = {i: (xs[i] + (BRANCH_STEP * mx / m if m > 0 else 0.0) + jx,
                         ys[i] + (BRANCH_STEP * my / m if m > 0 else 0.0) + jy)}
            others = [k for k in range(n) if k != pa and k != pb]
            for k, o in enumerate(others):
                j = nbrs[k] if quirks.branch_by_position else nbrs[o]
                if j < first:
                    continue
                moves[j] = (xs[j] + BRANCH_STEP * (d[st][0] - d[o][0]) + jx,
                            ys[j] + BRANCH_STEP * (d[st][1] - d[o][1]) + jy)
            if keep_inside and any(abs(x) > s.half or abs(y) > s.half
                                   for x, y in moves.values()):
                continue
            old_sum = stored[i] + sum(stored[j] for j in nbrs)
            old = {j: (xs[j], ys[j]) for j in moves}
            for j, (x, y) in moves.items():
                xs[j], ys[j] = x, y
            fresh = {j: node_energy(s, j) for j in [i] + nbrs}
            new_sum = fresh[i] + sum(fresh[j] for j in nbrs)
            if not (new_sum < old_sum or (u[i][2] < BRANCH_UPHILL_PROBABILITY
                                          and new_sum < BRANCH_UPHILL_LIMIT * old_sum)):
                for j, (x, y) in old.items():
                    xs[j], ys[j] = x, y
                continue
            accepted += 1
            for j, e in fresh.items():
                stored[j] = e
            if not quirks.stale_second_ring:
                for j in {k for moved in moves for k in s.neighbours(moved)} - set(fresh):
                    stored[j] = node_energy(s, j)
    return accepted
