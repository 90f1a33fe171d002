"""Closest approach of the deformed fiber cells: the contact search of cross-link formation.

Each cell's deformed centre line is the quadratic x(xi) = sum_i N_i(xi) x_i through its
deformed nodes (vertex 0, vertex 1, midpoint; xi in [0, 1] from vertex 0 to vertex 1): the
geometry the P2 beam represents. Candidate cell pairs are those with points sampled along the
curves at most SPACING apart that lie within reach + SPACING of each other: two curves whose
closest points are within `reach` have such samples. Their closest pair of samples starts a
projected Newton on (xi_a, xi_b) for the closest points. `NearPairs` keeps a list of the
cell pairs that may come that close (a broad phase: a KD-tree over the cells' bounding
circles, scipy.spatial) while the cells move less than its skin allows (a Verlet list), and
gives the same pairs and starts as a search among every cell pair.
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
SKIN = 4 * SPACING    # L_f: NearPairs' margin. Any skin gives the same pairs; 0.4 against 0.2
                      # rebuilds 58 against 177 times in a formation run (10 L_f, seed 2),
                      # each rebuild a KD-tree search, for ~1.5x longer lists
ROUNDING = 1e-9       # L_f: a margin of the broad phase's bounds (it may keep more pairs)


def p2_basis(xi: np.ndarray) -> np.ndarray:
    """(..., 3) values of the P2 basis at xi in [0, 1] (vertex 0, vertex 1, midpoint)."""
    xi = np.asarray(xi, float)
    N = np.empty(xi.shape + (3,))
    N[..., 0] = (1 - xi) * (1 - 2 * xi)
    N[..., 1] = xi * (2 * xi - 1)
    N[..., 2] = 4 * xi * (1 - xi)
    return N


def closest_points(na: np.ndarray, nb: np.ndarray, sa: np.ndarray, sb: np.ndarray):
    """(distance, xi_a, xi_b) of the closest points of pairs of quadratic curves (nodes
    (k, 3, 2) each), by up to NEWTON_ITERATIONS projected Newton iterations on
    1/2 |x_b - x_a|^2 from (sa, sb) (compiled: model/contact_kernels.py, imported here so
    that only a run with formation pays numba's import, ~0.4 s)."""
    from fenics_fiber.model.contact_kernels import closest_pairs
    f, sa, sb = closest_pairs(np.ascontiguousarray(na.reshape(len(na), 6), dtype=float),
                              np.ascontiguousarray(nb.reshape(len(nb), 6), dtype=float),
                              np.ascontiguousarray(sa, dtype=float),
                              np.ascontiguousarray(sb, dtype=float), NEWTON_ITERATIONS)
    return np.sqrt(f), sa, sb


def _sample_counts(nodes: np.ndarray) -> np.ndarray:
    """Samples per cell, at most SPACING apart along its curve (from ARC_FACTOR x its node
    polygon's length); cell c's are its curve at xi = i / (counts[c] - 1). Refuses (before
    any allocation) a state with more than MAX_SAMPLES in all: a diverged iterate."""
    with np.errstate(invalid="ignore", over="ignore"):     # not finite: refused below
        poly = np.hypot(*(nodes[:, 2] - nodes[:, 0]).T) + np.hypot(*(nodes[:, 1] - nodes[:, 2]).T)
        total = float(np.sum(ARC_FACTOR * poly / SPACING))
    if not total <= MAX_SAMPLES:
        raise OverflowError(f"the deformed fibers are {poly.sum():.3g} L_f long in all (not "
                            "a state a contact search can serve)")
    return np.ceil(ARC_FACTOR * poly / SPACING).astype(np.int64) + 1


def _pairs_within(nodes: np.ndarray, radius: float) -> np.ndarray:
    """Sorted cell pairs (k, 2; i < j) whose curves may come within radius of each other: a
    superset of those that do. Each curve lies in the circle about its chord's midpoint of
    radius half the chord plus its bow; a KD-tree over the midpoints finds the pairs of
    circles within radius, and distance_bound keeps those whose bound is within it (a
    margin of ROUNDING for the round-off of either test)."""
    mid = 0.5 * (nodes[:, 0] + nodes[:, 1])
    size = 0.5 * np.hypot(*(nodes[:, 1] - nodes[:, 0]).T) + np.hypot(*(nodes[:, 2] - mid).T)
    pairs = cKDTree(mid).query_pairs(2 * size.max(initial=0.0) + radius + ROUNDING,
                                     output_type="ndarray").reshape(-1, 2)
    a, b = pairs[:, 0], pairs[:, 1]
    pairs = pairs[np.hypot(*(mid[a] - mid[b]).T) <= size[a] + size[b] + radius + ROUNDING]
    pairs = pairs[distance_bound(nodes, pairs) <= radius + ROUNDING]
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def distance_bound(nodes: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """A lower bound of the distance of the curves of each cell pair (k, 2): the distance of
    their chords less both bows, since every point of a curve lies within its bow
    |x_m - (x_0 + x_1) / 2| of its chord (x(xi) = chord(xi) + 4 xi (1 - xi) (x_m - mid);
    compiled: model/contact_kernels.py)."""
    from fenics_fiber.model.contact_kernels import chord_bounds
    bow = np.hypot(*(nodes[:, 2] - 0.5 * (nodes[:, 0] + nodes[:, 1])).T)
    return chord_bounds(np.ascontiguousarray(nodes.reshape(len(nodes), 6), dtype=float), bow,
                        np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1]))


def closest_samples(nodes: np.ndarray, pairs: np.ndarray, reach: float, counts=None):
    """Of the cell pairs `pairs` (k, 2), those with samples within reach + SPACING, and the
    xi of their closest pair of samples (the first of equal ones, cell a's samples outer).
    counts: `_sample_counts(nodes)` if already computed."""
    pairs = pairs[distance_bound(nodes, pairs) <= reach + SPACING]    # no samples closer
    counts = _sample_counts(nodes) if counts is None else counts
    ca, cb = counts[pairs[:, 0]], counts[pairs[:, 1]]
    sizes = ca * cb                   # the sample pairs compared (a bound on the work)
    if not sizes.sum() <= MAX_SAMPLES:
        raise OverflowError(f"{sizes.sum():.3g} pairs of fiber samples near each other (not "
                            "a state a contact search can serve)")
    from fenics_fiber.model.contact_kernels import least_curve_gaps
    least, ia, ib = least_curve_gaps(np.ascontiguousarray(nodes.reshape(len(nodes), 6),
                                                          dtype=float), counts,
                                     pairs[:, 0].copy(), pairs[:, 1].copy())
    keep = least <= reach + SPACING
    xi = np.stack([ia / (ca - 1), ib / (cb - 1)], axis=1)
    return pairs[keep], xi[keep]


class NearPairs:
    """The cell pairs whose curves may come closer than a reach, and the starts of their
    closest-point search, as `closest_samples` finds them among every cell pair: from a list
    of the eligible pairs within reach + skin at the positions it was built at, valid while
    reach + SPACING + 2 BASIS_BOUND max|node motion| <= that reach + skin (L_f)."""

    def __init__(self, eligible, skin: float = SKIN):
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
        counts = _sample_counts(nodes)      # first: it refuses a diverged state
        if not self._valid(nodes, reach):
            pairs = _pairs_within(nodes, reach + self.skin + SPACING)
            self.pairs = pairs[self.eligible(pairs)]
            self.nodes, self.reach = nodes.copy(), reach
            self.builds += 1
        return closest_samples(nodes, self.pairs, reach, counts)


def segments_distance(A0, A1, B0, B1) -> np.ndarray:
    """Distance of pairs of straight 2D segments (arrays (n, 2)): 0 if they cross, else the
    nearest of the four endpoint-to-segment distances (compiled: model/contact_kernels.py)."""
    from fenics_fiber.model.contact_kernels import segment_distances
    return segment_distances(*(np.ascontiguousarray(P, dtype=float) for P in (A0, A1, B0, B1)))
