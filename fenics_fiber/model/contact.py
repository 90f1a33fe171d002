"""Closest approach of the deformed fiber cells: the contact search of cross-link formation.

Each cell's deformed centre line is the quadratic x(xi) = sum_i N_i(xi) x_i through its
deformed nodes (vertex 0, vertex 1, midpoint; xi in [0, 1] from vertex 0 to vertex 1): the
geometry the P2 beam represents. Candidate cell pairs come from a KD-tree over points sampled
along the curves at most `spacing` apart (scipy.spatial): two curves whose closest points are
within `reach` have samples within reach + spacing. The closest points of each candidate pair
are then found by projected Newton on (xi_a, xi_b), started at its closest pair of samples.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

NEWTON_ITERATIONS = 12
ARC_FACTOR = 1.25     # samples per cell from 1.25 x its node polygon's length (>= the arc)


def p2_basis(xi: np.ndarray) -> np.ndarray:
    """(..., 3) values of the P2 basis at xi in [0, 1] (vertex 0, vertex 1, midpoint)."""
    xi = np.asarray(xi, float)
    return np.stack([(1 - xi) * (1 - 2 * xi), xi * (2 * xi - 1), 4 * xi * (1 - xi)], axis=-1)


def _curve(nodes: np.ndarray, xi: np.ndarray):
    """Position, first and second derivative in xi of the quadratic curves `nodes` (k, 3, 2)
    at xi (k,)."""
    N = p2_basis(xi)
    dN = np.stack([4 * xi - 3, 4 * xi - 1, 4 - 8 * xi], axis=-1)
    ddN = np.array([4.0, 4.0, -8.0])
    return (np.einsum("kj,kjd->kd", N, nodes), np.einsum("kj,kjd->kd", dN, nodes),
            np.einsum("j,kjd->kd", ddN, nodes))


def _distance2(na, nb, sa, sb):
    d = _curve(nb, sb)[0] - _curve(na, sa)[0]
    return (d * d).sum(axis=1)


def closest_points(na: np.ndarray, nb: np.ndarray, sa: np.ndarray, sb: np.ndarray):
    """(distance, xi_a, xi_b) of the closest points of pairs of quadratic curves (nodes
    (k, 3, 2) each), by projected Newton on 1/2 |x_b - x_a|^2 from (sa, sb), with
    backtracking."""
    sa, sb = sa.astype(float).copy(), sb.astype(float).copy()
    f = _distance2(na, nb, sa, sb)
    for _ in range(NEWTON_ITERATIONS):
        xa, ta, aa = _curve(na, sa)
        xb, tb, ab = _curve(nb, sb)
        d = xb - xa
        g = np.stack([-(d * ta).sum(1), (d * tb).sum(1)], axis=1)
        haa, hbb, hab = (ta * ta).sum(1) - (d * aa).sum(1), (tb * tb).sum(1) + (d * ab).sum(1), \
            -(ta * tb).sum(1)
        convex = (haa > 0) & (haa * hbb - hab**2 > 0)
        haa = np.where(convex, haa, (ta * ta).sum(1))        # else Gauss-Newton
        hbb = np.where(convex, hbb, (tb * tb).sum(1))
        damp = 1e-9 * (haa + hbb) + 1e-300
        haa, hbb = haa + damp, hbb + damp
        det = haa * hbb - hab**2
        step = -np.stack([hbb * g[:, 0] - hab * g[:, 1], haa * g[:, 1] - hab * g[:, 0]],
                         axis=1) / det[:, None]
        # a variable at its bound with the gradient pointing out stays; the other then takes
        # its own 1D Newton step (projected Newton)
        held_a = ((sa <= 0) & (g[:, 0] > 0)) | ((sa >= 1) & (g[:, 0] < 0))
        held_b = ((sb <= 0) & (g[:, 1] > 0)) | ((sb >= 1) & (g[:, 1] < 0))
        step[:, 0] = np.where(held_a, 0.0, np.where(held_b, -g[:, 0] / haa, step[:, 0]))
        step[:, 1] = np.where(held_b, 0.0, np.where(held_a, -g[:, 1] / hbb, step[:, 1]))
        scale = np.ones(len(sa))
        for _ in range(5):                                   # backtracking
            trial_a = np.clip(sa + scale * step[:, 0], 0, 1)
            trial_b = np.clip(sb + scale * step[:, 1], 0, 1)
            f_new = _distance2(na, nb, trial_a, trial_b)
            worse = f_new > f
            if not worse.any():
                break
            scale = np.where(worse, 0.5 * scale, scale)
        better = f_new <= f
        sa, sb = np.where(better, trial_a, sa), np.where(better, trial_b, sb)
        f = np.where(better, f_new, f)
    return np.sqrt(f), sa, sb


def near_cell_pairs(nodes: np.ndarray, reach: float, spacing: float = 0.1):
    """Cell pairs (k, 2; i < j) whose curves may come closer than `reach`, with the xi of
    their closest pair of samples (k, 2)."""
    poly = np.hypot(*(nodes[:, 2] - nodes[:, 0]).T) + np.hypot(*(nodes[:, 1] - nodes[:, 2]).T)
    counts = np.ceil(ARC_FACTOR * poly / spacing).astype(np.int64) + 1
    owner = np.repeat(np.arange(len(nodes)), counts)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    xi = (np.arange(owner.size) - first[owner]) / (counts[owner] - 1)
    samples = _curve(nodes[owner], xi)[0]
    hits = cKDTree(samples).query_pairs(reach + spacing, output_type="ndarray").reshape(-1, 2)
    hits = np.where((owner[hits[:, :1]] > owner[hits[:, 1:]]), hits[:, ::-1], hits)
    cells = owner[hits]
    keep = cells[:, 0] != cells[:, 1]
    hits, cells = hits[keep], cells[keep]
    gap = np.hypot(*(samples[hits[:, 1]] - samples[hits[:, 0]]).T)
    order = np.lexsort((gap, cells[:, 1], cells[:, 0]))          # per pair: the closest first
    first = np.unique(cells[order] @ np.array([len(nodes), 1]), return_index=True)[1]
    pick = order[first]
    return cells[pick], xi[hits[pick]]


def segments_distance(A0, A1, B0, B1) -> np.ndarray:
    """Distance of pairs of straight 2D segments (arrays (n, 2)): 0 if they cross, else the
    nearest of the four endpoint-to-segment distances."""
    def point_segment(P, A, B):
        d = B - A
        t = np.clip(np.einsum("nk,nk->n", P - A, d)
                    / np.maximum(np.einsum("nk,nk->n", d, d), 1e-300), 0.0, 1.0)
        return np.hypot(*(A + t[:, None] * d - P).T)
    da, db, w = A1 - A0, B1 - B0, B0 - A0
    cross = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * db[:, 1] - w[:, 1] * db[:, 0]) / cross
        t = (w[:, 0] * da[:, 1] - w[:, 1] * da[:, 0]) / cross
    crossing = (cross != 0) & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    d = np.min([point_segment(A0, B0, B1), point_segment(A1, B0, B1),
                point_segment(B0, A0, A1), point_segment(B1, A0, A1)], axis=0)
    return np.where(crossing, 0.0, d)
