"""The contact search's inner loops, compiled (numba; model/contact.py calls them): the
distance of pairs of straight segments, the chord bound and the closest pair of samples of
cell pairs, and the
closest points of pairs of quadratic curves by up to `iterations` projected Newton
iterations with backtracking on 1/2 |x_b - x_a|^2 over [0, 1]^2.

Each curve is given by the six coordinates of its nodes: x0, y0 (vertex 0), x1, y1 (vertex
1), xm, ym (midpoint); x(xi) = N0 x0 + N1 x1 + Nm xm with the P2 basis. The arithmetic is
written out in a fixed order and compiled without fast-math, so every pair gets the same
floats as a numpy version of the same expressions: results do not depend on the batch a
pair is in. Division by zero gives inf or NaN as in numpy (error_model "numpy").
"""
from __future__ import annotations

import math

import numba
import numpy as np

BACKTRACKS = 5      # halvings of a step that does not decrease the distance

_jit = numba.njit(cache=True, error_model="numpy")


@_jit
def _unit(x):
    """x clipped to [0, 1]; NaN kept, -0 made +0."""
    if x != x:
        return x
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x


@_jit
def _point(c, xi):
    n0, n1, nm = (1 - xi) * (1 - 2 * xi), xi * (2 * xi - 1), 4 * xi * (1 - xi)
    return n0 * c[0] + n1 * c[2] + nm * c[4], n0 * c[1] + n1 * c[3] + nm * c[5]


@_jit
def _distance2(a, b, sa, sb):
    xa, ya = _point(a, sa)
    xb, yb = _point(b, sb)
    dx, dy = xb - xa, yb - ya
    return dx * dx + dy * dy


@_jit
def _tangent(c, xi):
    d0, d1, dm = 4 * xi - 3, 4 * xi - 1, 4 - 8 * xi
    return d0 * c[0] + d1 * c[2] + dm * c[4], d0 * c[1] + d1 * c[3] + dm * c[5]


@_jit
def _box_step(sa, sb, g0, g1, haa, hbb, hab):
    """The step (da, db) to the minimiser over [0, 1]^2 of the convex quadratic model
    g . d + d . H d / 2 from (sa, sb): the Newton point if it lies inside, else the best
    minimiser along an edge (clipped to it; the first of equal ones)."""
    det = haa * hbb - hab * hab
    best_a, best_b = -(hbb * g0 - hab * g1) / det, -(haa * g1 - hab * g0) / det
    inside = (sa + best_a >= 0) and (sa + best_a <= 1) and (sb + best_b >= 0) and \
        (sb + best_b <= 1)
    value = 0.5 * (g0 * best_a + g1 * best_b) if inside else np.inf
    for edge in (0.0, 1.0):
        da, db = edge - sa, edge - sb             # a on the edge and b free, then b on it
        for side in range(2):
            if side == 0:
                d0, d1 = da, _unit(sb - (g1 + hab * da) / hbb) - sb
            else:
                d0, d1 = _unit(sa - (g0 + hab * db) / haa) - sa, db
            q = (g0 * d0 + g1 * d1) + 0.5 * (haa * (d0 * d0) + 2 * hab * d0 * d1
                                             + hbb * (d1 * d1))
            if q < value:
                best_a, best_b, value = d0, d1, q
    return best_a, best_b


@_jit
def _curvature(c):
    """Second derivative (x, y) in xi (constant along a quadratic)."""
    return 4.0 * c[0] + 4.0 * c[2] + -8.0 * c[4], 4.0 * c[1] + 4.0 * c[3] + -8.0 * c[5]


@_jit
def _newton_step(a, b, aa, ab, sa, sb, f):
    """One projected Newton iteration with backtracking (aa, ab: the curves' second
    derivatives): the new (sa, sb, f)."""
    xa, ya = _point(a, sa)
    xb, yb = _point(b, sb)
    tax, tay = _tangent(a, sa)
    tbx, tby = _tangent(b, sb)
    (aax, aay), (abx, aby) = aa, ab
    dx, dy = xb - xa, yb - ya
    g0, g1 = -(dx * tax + dy * tay), dx * tbx + dy * tby
    tata, tbtb = tax * tax + tay * tay, tbx * tbx + tby * tby
    haa, hbb = tata - (dx * aax + dy * aay), tbtb + (dx * abx + dy * aby)
    hab = -(tax * tbx + tay * tby)
    if not ((haa > 0) and (haa * hbb - hab * hab > 0)):     # not convex: Gauss-Newton
        haa, hbb = tata, tbtb
    damp = 1e-9 * (haa + hbb) + 1e-300
    step_a, step_b = _box_step(sa, sb, g0, g1, haa + damp, hbb + damp, hab)
    scale = 1.0
    trial_a, trial_b, f_new = sa, sb, f
    for _ in range(BACKTRACKS):
        trial_a, trial_b = _unit(sa + scale * step_a), _unit(sb + scale * step_b)
        f_new = _distance2(a, b, trial_a, trial_b)
        if not f_new > f:
            break
        scale = 0.5 * scale
    if f_new <= f:
        return trial_a, trial_b, f_new
    return sa, sb, f


@_jit
def closest_pairs(ca, cb, sa, sb, iterations):
    """(f, sa, sb): the squared distance |x_b - x_a|^2 and the parameters of the
    closest points of the curves with node coordinates ca, cb (k, 6), from the starts
    sa, sb (k,). A pair that an iteration leaves unchanged has converged and stops."""
    k = ca.shape[0]
    f_out, sa_out, sb_out = np.empty(k), np.empty(k), np.empty(k)
    for i in range(k):
        a, b = ca[i], cb[i]
        aa, ab = _curvature(a), _curvature(b)
        s, t = sa[i], sb[i]
        f = _distance2(a, b, s, t)
        for _ in range(iterations):
            s2, t2, f2 = _newton_step(a, b, aa, ab, s, t, f)
            moved = (s2 != s) or (t2 != t) or (f2 != f)
            s, t, f = s2, t2, f2
            if not moved:
                break
        f_out[i], sa_out[i], sb_out[i] = f, s, t
    return f_out, sa_out, sb_out


@_jit
def _lesser(a, b):
    """min(a, b) as numpy's minimum: NaN if either is."""
    if a != a:
        return a
    if b != b or b < a:
        return b
    return a


@_jit
def _point_segment(px, py, ax, ay, bx, by):
    """Distance of point P to segment AB (t clipped to [0, 1]; NaN kept)."""
    dx, dy = bx - ax, by - ay
    dd = dx * dx + dy * dy
    if dd < 1e-300:                 # numpy's maximum(dd, 1e-300); NaN stays NaN
        dd = 1e-300
    t = ((px - ax) * dx + (py - ay) * dy) / dd
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return math.hypot(ax + t * dx - px, ay + t * dy - py)


@_jit
def _segment_distance(a0x, a0y, a1x, a1y, b0x, b0y, b1x, b1y):
    """Distance of the straight segments A0A1, B0B1: 0 if they cross, else the nearest of
    the four endpoint-to-segment distances."""
    dax, day, dbx, dby = a1x - a0x, a1y - a0y, b1x - b0x, b1y - b0y
    wx, wy = b0x - a0x, b0y - a0y
    cross = dax * dby - day * dbx
    s = (wx * dby - wy * dbx) / cross
    t = (wx * day - wy * dax) / cross
    if cross != 0 and s >= 0 and s <= 1 and t >= 0 and t <= 1:
        return 0.0
    d = _point_segment(a0x, a0y, b0x, b0y, b1x, b1y)
    d = _lesser(d, _point_segment(a1x, a1y, b0x, b0y, b1x, b1y))
    d = _lesser(d, _point_segment(b0x, b0y, a0x, a0y, a1x, a1y))
    return _lesser(d, _point_segment(b1x, b1y, a0x, a0y, a1x, a1y))


@_jit
def segment_distances(a0, a1, b0, b1):
    """Distance of each pair of straight 2D segments A0A1, B0B1 (arrays (n, 2))."""
    n = a0.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = _segment_distance(a0[i, 0], a0[i, 1], a1[i, 0], a1[i, 1],
                                   b0[i, 0], b0[i, 1], b1[i, 0], b1[i, 1])
    return out


@_jit
def chord_bounds(nodes, bow, cells_a, cells_b):
    """Per cell pair: the distance of the two cells' chords (vertex 0 to vertex 1 of the
    nodes (cells, 6)) less both cells' bows, subtracted in that order."""
    k = cells_a.shape[0]
    out = np.empty(k)
    for p in range(k):
        a, b = nodes[cells_a[p]], nodes[cells_b[p]]
        d = _segment_distance(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3])
        out[p] = d - bow[cells_a[p]] - bow[cells_b[p]]
    return out


@_jit
def least_curve_gaps(nodes, counts, cells_a, cells_b):
    """(gap, ia, ib) per cell pair: the least distance of the two curves' samples and the
    indices of the first pair of samples at it, cell a's samples outer. Cell c's samples
    are its curve (nodes (cells, 6)) at xi = i / (counts[c] - 1), i = 0 ... counts[c] - 1,
    with the floats of p2_basis (model/contact.py) applied to the nodes in numpy."""
    k = cells_a.shape[0]
    gap = np.empty(k)
    ia, ib = np.empty(k, np.int64), np.empty(k, np.int64)
    for p in range(k):
        a, b = nodes[cells_a[p]], nodes[cells_b[p]]
        na, nb = counts[cells_a[p]], counts[cells_b[p]]
        xb, yb = np.empty(nb), np.empty(nb)
        for j in range(nb):
            xb[j], yb[j] = _point(b, j / (nb - 1))
        best, bi, bj = np.inf, 0, 0
        for i in range(na):
            xa, ya = _point(a, i / (na - 1))
            for j in range(nb):
                g = math.hypot(xb[j] - xa, yb[j] - ya)
                if g < best:
                    best, bi, bj = g, i, j
        gap[p], ia[p], ib[p] = best, bi, bj
    return gap, ia, ib
