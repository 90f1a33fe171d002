"""Closest approach of the deformed fiber cells: the contact search of cross-link formation.

Each cell's deformed centre line is the quadratic x(xi) = sum_i N_i(xi) x_i through its
deformed nodes (vertex 0, vertex 1, midpoint; xi in [0, 1] from vertex 0 to vertex 1): the
geometry the P2 beam represents. Candidate cell pairs are those with points sampled along the
curves at most SPACING apart that lie within reach + SPACING of each other: two curves whose
closest points are within `reach` have such samples. Their closest pair of samples starts a
projected Newton on (xi_a, xi_b) for the closest points. A KD-tree over the samples
(scipy.spatial) finds the pairs; `NearPairs` keeps its list while the cells move less than
its skin allows (a Verlet list), and gives the same pairs and starts as a new search.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

NEWTON_ITERATIONS = 12
ARC_FACTOR = 1.25     # samples per cell from 1.25 x its node polygon's length (>= the arc)
SPACING = 0.1         # L_f: the largest distance of a cell's neighbouring samples
MAX_SAMPLES = 20_000_000   # samples, or pairs of samples compared, of one search (~1 GB of
                           # work arrays): 1.6e6 L_f of fibers in all, or ~20x the pairs of the
                           # paper's 60 L_f network with formation (4.7e5 measured at 40 L_f):
                           # beyond any network the budget admits (a diverged iterate)
BASIS_BOUND = 1.25    # max over xi of sum_i |N_i(xi)|: a curve point moves <= this x its nodes


def p2_basis(xi: np.ndarray) -> np.ndarray:
    """(..., 3) values of the P2 basis at xi in [0, 1] (vertex 0, vertex 1, midpoint)."""
    xi = np.asarray(xi, float)
    N = np.empty(xi.shape + (3,))
    N[..., 0] = (1 - xi) * (1 - 2 * xi)
    N[..., 1] = xi * (2 * xi - 1)
    N[..., 2] = 4 * xi * (1 - xi)
    return N


def curve_point(nodes: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """(k, 2) positions on the quadratic curves `nodes` (k, 3, 2) at xi (k,)."""
    return np.column_stack(_Curves.of(nodes).point(xi))


def _unit(x: np.ndarray) -> np.ndarray:
    """x clipped to [0, 1] as np.clip(x, 0, 1) gives it (NaN kept; -0 made +0 by the added
    0), without np.clip's per-call overhead."""
    return np.minimum(np.maximum(x, 0.0), 1.0) + 0.0


class _Curves:
    """Quadratic curves as the coordinate columns of their nodes (6, k): x0, y0, x1, y1, xm,
    ym. The closest-point iteration works on (k,) arrays, one per coordinate, to keep its
    numpy calls few."""

    def __init__(self, columns: np.ndarray):
        self.columns = columns
        self.x0, self.y0, self.x1, self.y1, self.xm, self.ym = columns

    @classmethod
    def of(cls, nodes: np.ndarray) -> "_Curves":
        """The curves of nodes (k, 3, 2): vertex 0, vertex 1, midpoint."""
        return cls(nodes.reshape(len(nodes), 6).T)

    def take(self, rows: np.ndarray) -> "_Curves":
        """The curves `rows` (an index or mask array) of these."""
        return _Curves(self.columns[:, rows])

    def point(self, xi: np.ndarray):
        """Position (x, y) at xi (k,)."""
        n0, n1, nm = p2_basis(xi).T
        return (n0 * self.x0 + n1 * self.x1 + nm * self.xm,
                n0 * self.y0 + n1 * self.y1 + nm * self.ym)

    def tangent(self, xi: np.ndarray):
        """First derivative (x, y) in xi at xi (k,)."""
        d0, d1, dm = 4 * xi - 3, 4 * xi - 1, 4 - 8 * xi
        return (d0 * self.x0 + d1 * self.x1 + dm * self.xm,
                d0 * self.y0 + d1 * self.y1 + dm * self.ym)

    def curvature(self):
        """Second derivative (x, y) in xi (constant along a quadratic)."""
        return (4.0 * self.x0 + 4.0 * self.x1 + -8.0 * self.xm,
                4.0 * self.y0 + 4.0 * self.y1 + -8.0 * self.ym)


def _distance2(a: _Curves, b: _Curves, sa, sb):
    (xa, ya), (xb, yb) = a.point(sa), b.point(sb)
    dx, dy = xb - xa, yb - ya
    return dx * dx + dy * dy


def _box_step(sa, sb, g0, g1, haa, hbb, hab):
    """The step (da, db) to the minimiser over [0, 1]^2 of the convex quadratic model
    g . d + d . H d / 2 from (sa, sb): the Newton point if it lies inside, else the best
    minimiser along an edge (clipped to it)."""
    det = haa * hbb - hab * hab
    best_a, best_b = -(hbb * g0 - hab * g1) / det, -(haa * g1 - hab * g0) / det
    inside = (sa + best_a >= 0) & (sa + best_a <= 1) & (sb + best_b >= 0) & (sb + best_b <= 1)
    value = np.where(inside, 0.5 * (g0 * best_a + g1 * best_b), np.inf)   # the model there
    for edge in (0.0, 1.0):
        da, db = edge - sa, edge - sb             # a on the edge and b free, then b on it
        for d0, d1 in ((da, _unit(sb - (g1 + hab * da) / hbb) - sb),
                       (_unit(sa - (g0 + hab * db) / haa) - sa, db)):
            q = (g0 * d0 + g1 * d1) + 0.5 * (haa * (d0 * d0) + 2 * hab * d0 * d1
                                             + hbb * (d1 * d1))
            better = q < value
            best_a, best_b = np.where(better, d0, best_a), np.where(better, d1, best_b)
            value = np.where(better, q, value)
    return best_a, best_b


def _newton_step(a: _Curves, b: _Curves, sa, sb, f):
    """One projected Newton iteration with backtracking on 1/2 |x_b - x_a|^2 over
    [0, 1]^2: the new (sa, sb, f) of each pair."""
    (xa, ya), (xb, yb) = a.point(sa), b.point(sb)
    (tax, tay), (tbx, tby) = a.tangent(sa), b.tangent(sb)
    (aax, aay), (abx, aby) = a.curvature(), b.curvature()
    dx, dy = xb - xa, yb - ya
    g0, g1 = -(dx * tax + dy * tay), dx * tbx + dy * tby
    tata, tbtb = tax * tax + tay * tay, tbx * tbx + tby * tby
    haa, hbb = tata - (dx * aax + dy * aay), tbtb + (dx * abx + dy * aby)
    hab = -(tax * tbx + tay * tby)
    convex = (haa > 0) & (haa * hbb - hab * hab > 0)
    haa, hbb = np.where(convex, haa, tata), np.where(convex, hbb, tbtb)   # else Gauss-Newton
    damp = 1e-9 * (haa + hbb) + 1e-300
    step_a, step_b = _box_step(sa, sb, g0, g1, haa + damp, hbb + damp, hab)
    scale = np.ones(len(sa))
    for _ in range(5):                                   # backtracking
        trial_a, trial_b = _unit(sa + scale * step_a), _unit(sb + scale * step_b)
        f_new = _distance2(a, b, trial_a, trial_b)
        worse = f_new > f
        if not worse.any():
            break
        scale = np.where(worse, 0.5 * scale, scale)
    better = f_new <= f
    return np.where(better, trial_a, sa), np.where(better, trial_b, sb), \
        np.where(better, f_new, f)


def closest_points(na: np.ndarray, nb: np.ndarray, sa: np.ndarray, sb: np.ndarray):
    """(distance, xi_a, xi_b) of the closest points of pairs of quadratic curves (nodes
    (k, 3, 2) each), by up to NEWTON_ITERATIONS projected Newton iterations on
    1/2 |x_b - x_a|^2 from (sa, sb). A pair that an iteration leaves unchanged has converged
    (the next would leave it so too) and iterates no more."""
    sa, sb = sa.astype(float).copy(), sb.astype(float).copy()
    a, b = _Curves.of(na), _Curves.of(nb)
    f = _distance2(a, b, sa, sb)
    active = np.arange(len(sa))
    for _ in range(NEWTON_ITERATIONS):
        if not active.size:
            break
        new = _newton_step(a, b, sa[active], sb[active], f[active])
        moved = (new[0] != sa[active]) | (new[1] != sb[active]) | (new[2] != f[active])
        sa[active], sb[active], f[active] = new
        active = active[moved]
        if not moved.all():
            a, b = a.take(moved), b.take(moved)
    return np.sqrt(f), sa, sb


def _samples(nodes: np.ndarray):
    """Points along every curve at most SPACING apart: positions (n, 2), the first sample
    of each cell and each cell's count (the samples of cell c are first[c] ... +count-1, at
    xi from 0 to 1)."""
    with np.errstate(invalid="ignore", over="ignore"):     # not finite: refused below
        poly = np.hypot(*(nodes[:, 2] - nodes[:, 0]).T) + np.hypot(*(nodes[:, 1] - nodes[:, 2]).T)
        total = float(np.sum(ARC_FACTOR * poly / SPACING))
    if not total <= MAX_SAMPLES:
        raise OverflowError(f"the deformed fibers are {poly.sum():.3g} L_f long in all (not "
                            "a state a contact search can serve)")
    counts = np.ceil(ARC_FACTOR * poly / SPACING).astype(np.int64) + 1
    owner = np.repeat(np.arange(len(nodes)), counts)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    xi = (np.arange(owner.size) - first[owner]) / (counts[owner] - 1)
    return curve_point(nodes[owner], xi), first, counts


def _pairs_within(samples, first, counts, radius) -> np.ndarray:
    """Sorted unique cell pairs (k, 2; i < j) with samples within radius of each other."""
    owner = np.repeat(np.arange(len(counts)), counts)
    cells = np.sort(owner[cKDTree(samples).query_pairs(radius, output_type="ndarray")
                          .reshape(-1, 2)], axis=1)
    keys = np.unique(cells[cells[:, 0] != cells[:, 1]] @ np.array([len(counts), 1]))
    return np.stack([keys // len(counts), keys % len(counts)], axis=1)


def distance_bound(nodes: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """A lower bound of the distance of the curves of each cell pair (k, 2): the distance of
    their chords less both bows, since every point of a curve lies within its bow
    |x_m - (x_0 + x_1) / 2| of its chord (x(xi) = chord(xi) + 4 xi (1 - xi) (x_m - mid))."""
    bow = np.hypot(*(nodes[:, 2] - 0.5 * (nodes[:, 0] + nodes[:, 1])).T)
    a, b = pairs[:, 0], pairs[:, 1]
    return segments_distance(nodes[a, 0], nodes[a, 1], nodes[b, 0], nodes[b, 1]) \
        - bow[a] - bow[b]


def closest_samples(nodes: np.ndarray, pairs: np.ndarray, reach: float, samples=None):
    """Of the cell pairs `pairs` (k, 2), those with samples within reach + SPACING, and the
    xi of their closest pair of samples (the first of equal ones, cell a's samples outer).
    samples: `_samples(nodes)` if already computed."""
    pairs = pairs[distance_bound(nodes, pairs) <= reach + SPACING]    # no samples closer
    samples, first, counts = _samples(nodes) if samples is None else samples
    ca, cb = counts[pairs[:, 0]], counts[pairs[:, 1]]
    sizes = ca * cb                                  # every sample pair of each cell pair
    if not sizes.sum() <= MAX_SAMPLES:
        raise OverflowError(f"{sizes.sum():.3g} pairs of fiber samples near each other (not "
                            "a state a contact search can serve)")
    starts = np.cumsum(sizes) - sizes
    pair = np.repeat(np.arange(len(pairs)), sizes)
    r = np.arange(pair.size) - np.repeat(starts, sizes)
    ia, ib = r // cb[pair], r % cb[pair]
    gap = np.hypot(*(samples[first[pairs[pair, 1]] + ib]
                     - samples[first[pairs[pair, 0]] + ia]).T)
    least = np.minimum.reduceat(gap, starts) if len(pairs) else np.zeros(0)
    at = np.flatnonzero(gap == least[pair])
    best = at[np.unique(pair[at], return_index=True)[1]]     # the first least of each pair
    keep = least <= reach + SPACING
    xi = np.stack([ia[best] / (ca - 1), ib[best] / (cb - 1)], axis=1)
    return pairs[keep], xi[keep]


class NearPairs:
    """The cell pairs whose curves may come closer than a reach, and the starts of their
    closest-point search, as `closest_samples` finds them among every cell pair: from a list
    of the eligible pairs within reach + skin at the positions it was built at, valid while
    reach + SPACING + 2 BASIS_BOUND max|node motion| <= that reach + skin (L_f)."""

    def __init__(self, eligible, skin: float = 2 * SPACING):
        """eligible: (k, 2) cell pairs -> bool mask of those that may ever be candidates."""
        self.eligible, self.skin = eligible, skin
        self.nodes = self.pairs = None
        self.reach = -np.inf
        self.builds = 0

    def _valid(self, nodes: np.ndarray, reach: float) -> bool:
        if self.nodes is None or nodes.shape != self.nodes.shape:
            return False
        motion = float(np.abs(nodes - self.nodes).max(initial=0.0)) * np.sqrt(2.0)
        return reach + SPACING + 2 * BASIS_BOUND * motion <= self.reach + self.skin

    def __call__(self, nodes: np.ndarray, reach: float):
        """(pairs (k, 2), xi starts (k, 2)) at the deformed cell nodes (cells, 3, 2)."""
        samples = None
        if not self._valid(nodes, reach):
            samples = _samples(nodes)
            pairs = _pairs_within(*samples, reach + self.skin + SPACING)
            self.pairs = pairs[self.eligible(pairs)]
            self.nodes, self.reach = nodes.copy(), reach
            self.builds += 1
        return closest_samples(nodes, self.pairs, reach, samples)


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
