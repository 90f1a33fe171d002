"""The lab generator's length optimisation: 5 rounds of 15 passes toward sum (l - l_fiber)^2
minimal, each pass a move pass or a swap pass, nodes visited in index order, each change
applied at once, energies read from the stored arrays (lab units)."""
from __future__ import annotations

from math import hypot
from statistics import median

from scipy.spatial import cKDTree

from fenics_fiber.network.lab.rules import (L_FIBER, PASSES, ROUNDS, SKIP_FACTOR,
                                            STEP_SIZES, SWAP_FRACTIONS, SWAP_WINDOW,
                                            UPHILL_ABOVE, UPHILL_LIMIT, Quirks)
from fenics_fiber.network.lab.state import LabState


def optimise_lengths(s: LabState, rng, quirks: Quirks, after_round=None):
    """Rounds 1-5. Before each, the swap-skip threshold 3 (median stored length - l_fiber)^2.
    The step factor (M - a) / M, M = PASSES x interior nodes, a = the moves (and with
    quirks.swaps_in_step the swaps) accepted so far in the round. A pass is a swap pass when
    one uniform is <= the round's swap fraction (quirks.draw_per_pass; off: each node draws,
    the swapping nodes' trials come first). `after_round(j, counts)` hears each round's
    counts: accepted_moves (uphill ones too), accepted_uphill_moves, accepted_swaps,
    swap_passes, swap_skip_threshold."""
    budget = PASSES * (s.n - s.n_edge)
    for j in range(ROUNDS):
        threshold = SKIP_FACTOR * (median(s.stored_len) - L_FIBER) ** 2
        c = {"accepted_moves": 0, "accepted_uphill_moves": 0, "accepted_swaps": 0,
             "swap_passes": 0, "swap_skip_threshold": threshold}
        for _ in range(PASSES):
            if quirks.draw_per_pass:
                swap_pass = rng.random() <= SWAP_FRACTIONS[j]
                swapping = [swap_pass] * s.n
                c["swap_passes"] += swap_pass
            else:
                swapping = (rng.random(s.n) <= SWAP_FRACTIONS[j]).tolist()
            if any(swapping):
                c["accepted_swaps"] += _swap_pass(s, threshold, swapping, rng, quirks)
            if not all(swapping):
                used = c["accepted_moves"] + (c["accepted_swaps"] if quirks.swaps_in_step
                                              else 0)
                moves, uphill = _move_pass(s, STEP_SIZES[j], budget, used, swapping, rng,
                                           quirks)
                c["accepted_moves"] += moves
                c["accepted_uphill_moves"] += uphill
        if after_round is not None:
            after_round(j, c)


def _move_pass(s: LabState, step: float, budget: int, used: int, swapping: list, rng,
               quirks: Quirks) -> tuple[int, int]:
    """Interior nodes in index order (those not swapping): a trial position within a square
    box of half-side step x (budget - used) / budget, used counting this pass's acceptances
    too. The node's energy: new at the trial, current from its rows' stored energies.
    Accepted if lower, or if below UPHILL_LIMIT x current when a fresh uniform exceeds
    UPHILL_ABOVE; the node's rows are then refreshed. Returns (accepted, uphill among them)."""
    xs, ys, a, b, rows = s.xs, s.ys, s.a, s.b, s.rows
    stored_len, stored_en = s.stored_len, s.stored_en
    n0 = s.n_edge
    u = rng.random((s.n - n0, 3)).tolist()
    h = s.half
    keep_inside = not quirks.nodes_leave_square
    accepted = uphill = 0
    for i in range(n0, s.n):
        if swapping[i]:
            continue
        ux, uy, ua = u[i - n0]
        size = step * (budget - used - accepted) / budget
        tx, ty = xs[i] + size * (2.0 * ux - 1.0), ys[i] + size * (2.0 * uy - 1.0)
        if keep_inside and (abs(tx) > h or abs(ty) > h):
            continue
        mine = rows[i]
        new = cur = 0.0
        lengths = []
        for r in mine:
            j = b[r] if a[r] == i else a[r]
            L = hypot(tx - xs[j], ty - ys[j])
            lengths.append(L)
            new += (L - L_FIBER) ** 2
            cur += stored_en[r]
        if new < cur:
            pass
        elif new < UPHILL_LIMIT * cur and ua > UPHILL_ABOVE:
            uphill += 1
        else:
            continue
        accepted += 1
        xs[i], ys[i] = tx, ty
        for r, L in zip(mine, lengths):
            stored_len[r] = L
            stored_en[r] = (L - L_FIBER) ** 2
    return accepted, uphill


def _swap_pass(s: LabState, threshold: float, swapping: list, rng, quirks: Quirks) -> int:
    """Nodes in index order (edge nodes too with quirks.edge_nodes_rewire), skipped when
    their rows' summed stored energy is below `threshold`. The node's worst row (largest
    stored energy, first on ties) ends at node3; candidates: nodes strictly 0.5-2 l_fiber
    from the node, not linked to it or to node3, tried by index (quirks.
    candidates_in_index_order; off: at random). A candidate's worst row ends at node4
    (skipped if linked to the node or node3). Rows (p1, p2), (q1, q2) become (p1, q2),
    (p2, q1) (quirks.stored_end_order; off: node-node4, node3-candidate), kept if their
    energies sum below the two stored ones; then the node's rows are refreshed, not the
    candidate's (quirks.stale_partner; off: both). One swap per node. Returns the accepted
    count."""
    lo, hi = SWAP_WINDOW[0] * L_FIBER, SWAP_WINDOW[1] * L_FIBER
    xs, ys, a, b, rows, en = s.xs, s.ys, s.a, s.b, s.rows, s.stored_en
    X = s.positions()
    ball = cKDTree(X).query_ball_point(X, hi)
    first = 0 if quirks.edge_nodes_rewire else s.n_edge
    accepted = 0

    def energy(i, j):
        return (hypot(xs[i] - xs[j], ys[i] - ys[j]) - L_FIBER) ** 2
    for i in range(first, s.n):
        mine = rows[i]
        if not swapping[i] or not mine or sum(en[r] for r in mine) < threshold:
            continue
        k1 = max(mine, key=en.__getitem__)
        node3 = b[k1] if a[k1] == i else a[k1]
        near = set(s.neighbours(i)) | set(s.neighbours(node3))
        xi, yi = xs[i], ys[i]
        cands = sorted(j for j in ball[i] if j not in near and j != i
                       and lo < hypot(xs[j] - xi, ys[j] - yi) < hi)
        if not quirks.candidates_in_index_order:
            cands = [cands[t] for t in rng.permutation(len(cands))]
        for c in cands:
            theirs = rows[c]
            if not theirs:
                continue
            k2 = max(theirs, key=en.__getitem__)
            node4 = b[k2] if a[k2] == c else a[k2]
            if node4 in near:
                continue
            if quirks.stored_end_order:
                f1, f2 = (a[k1], b[k2]), (b[k1], a[k2])
            else:
                f1, f2 = (i, node4), (node3, c)
            if energy(*f1) + energy(*f2) >= en[k1] + en[k2]:
                continue
            before = list(mine)
            s.rewire(k1, *f1)
            s.rewire(k2, *f2)
            for r in before if quirks.stale_partner else before + [k2]:
                s.refresh(r)
            accepted += 1
            break
    return accepted
