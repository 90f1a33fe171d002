"""The contact search of cross-link formation (fenics_fiber/model/contact.py) against brute
force on random curved cells."""
import numpy as np
import pytest
from scipy.optimize import minimize

from fenics_fiber.model.contact import (
    SPACING,
    NearPairs,
    closest_points,
    closest_samples,
    distance_bound,
    p2_basis,
    segments_distance,
)


def curve_point(nodes, xi):
    """(k, 2) positions on the quadratic curves `nodes` (k, 3, 2) at xi (k,), in numpy: the
    reference of the compiled sampling."""
    n0, n1, nm = p2_basis(xi).T
    (x0, y0), (x1, y1), (xm, ym) = nodes.transpose(1, 2, 0)
    return np.column_stack((n0 * x0 + n1 * x1 + nm * xm, n0 * y0 + n1 * y1 + nm * ym))


def random_cells(n, size, seed=0, bow=0.1):
    """n quadratic cells (n, 3, 2) of length ~0.3-0.8 L_f in a size x size square, bowed by
    up to `bow` of their length (vertex 0, vertex 1, midpoint)."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, size, (n, 2))
    angle, length = rng.uniform(0, np.pi, n), rng.uniform(0.3, 0.8, n)
    b = a + length[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    normal = np.stack([-np.sin(angle), np.cos(angle)], axis=1)
    mid = 0.5 * (a + b) + rng.uniform(-bow, bow, n)[:, None] * length[:, None] * normal
    return np.stack([a, b, mid], axis=1)


def dense_distance(nodes, pairs, k=801):
    """Distance of each pair of curves from k x k points along them (an upper bound within
    ~1e-6 L_f of the exact one)."""
    xi = np.linspace(0, 1, k)
    out = []
    for i, j in pairs:
        pa = curve_point(np.repeat(nodes[i:i + 1], k, 0), xi)
        pb = curve_point(np.repeat(nodes[j:j + 1], k, 0), xi)
        out.append(np.sqrt(((pa[:, None] - pb[None]) ** 2).sum(-1)).min())
    return np.array(out)


def refined_distance(a, b):
    """Distance of two curves: the dense minimum refined by L-BFGS-B on the squared
    distance (Nelder-Mead), over xi in [0, 1]^2."""
    xi = np.linspace(0, 1, 201)
    pa = curve_point(np.repeat(a[None], 201, 0), xi)
    pb = curve_point(np.repeat(b[None], 201, 0), xi)
    k = np.argmin(((pa[:, None] - pb[None]) ** 2).sum(-1))

    def f(s):
        gap = curve_point(b[None], s[1:]) - curve_point(a[None], s[:1])
        return float((gap ** 2).sum())
    res = minimize(f, [xi[k // 201], xi[k % 201]], bounds=[(0, 1), (0, 1)],
                   method="Nelder-Mead", options={"xatol": 1e-13, "fatol": 1e-30})
    return np.sqrt(min(res.fun, f(np.array([xi[k // 201], xi[k % 201]]))))


def all_pairs(n):
    i, j = np.triu_indices(n, 1)
    return np.stack([i, j], axis=1)


def test_distance_bound_is_a_lower_bound():
    nodes = random_cells(60, 3.0)
    pairs = all_pairs(60)[::7]
    exact = dense_distance(nodes, pairs, k=201)
    bound = distance_bound(nodes, pairs)
    assert (bound <= exact + 1e-12).all()
    assert np.corrcoef(bound, exact)[0, 1] > 0.99       # and a tight one for mild bows
    # compiled: the chords' distance less the two bows, as the numpy expression gives it
    bow = np.hypot(*(nodes[:, 2] - 0.5 * (nodes[:, 0] + nodes[:, 1])).T)
    a, b = pairs.T
    expect = segments_distance(nodes[a, 0], nodes[a, 1], nodes[b, 0], nodes[b, 1]) \
        - bow[a] - bow[b]
    assert np.array_equal(bound, expect)


def test_closest_points_of_parallel_and_curved_cells():
    # two straight parallel cells 0.01 apart, overlapping over half their length: distance
    # exactly 0.01, at any xi on the overlap
    na = np.array([[[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]]])
    nb = np.array([[[0.5, 0.01], [1.5, 0.01], [1.0, 0.01]]])
    d, sa, sb = closest_points(na, nb, np.array([0.9]), np.array([0.1]))
    assert d[0] == pytest.approx(0.01, abs=1e-14)
    # random curved pairs that come close, among them nearly parallel ones whose minimum lies
    # on an edge of [0, 1]^2 (a projection of the Newton step onto the box stopped there
    # before, at 3 of these pairs): Newton from the closest samples reaches the refined
    # minimum. Bows are up to 3% of the length, the 99th percentile of the cells of a network
    # contracted to 60%; with 10% a curve pair can have two near-equal local minima, and the
    # closest samples may start in the other's basin
    nodes = random_cells(200, 4.0, seed=11, bow=0.03)
    pairs, xi = closest_samples(nodes, all_pairs(200), 0.05)
    d, _, _ = closest_points(nodes[pairs[:, 0]], nodes[pairs[:, 1]], xi[:, 0], xi[:, 1])
    close = d < 0.05
    assert close.sum() >= 10
    for (i, j), got in zip(pairs[close], d[close]):
        assert got <= refined_distance(nodes[i], nodes[j]) + 1e-9


def test_near_pairs_equal_a_new_search_as_cells_move():
    nodes = random_cells(300, 5.0, seed=5)
    every = all_pairs(300)
    # some pairs never eligible; a skin smaller than the default, so that the moves below
    # outgrow it now and then
    near = NearPairs(lambda p: p[:, 0] % 3 != 2, skin=2 * SPACING)
    rng = np.random.default_rng(1)
    moved = nodes.copy()
    for step in range(12):
        moved = moved + rng.normal(0, 0.004, moved.shape)
        reach = 0.02 if step % 4 else 0.06
        pairs, xi = near(moved, reach)
        expect, expect_xi = closest_samples(moved, every[every[:, 0] % 3 != 2], reach)
        assert np.array_equal(pairs, expect) and np.array_equal(xi, expect_xi)
        # every pair within reach is there, and every listed pair has samples that close
        d = dense_distance(moved, expect[:40], k=101)
        assert (d <= reach + SPACING + 1e-12).all()
    assert 1 < near.builds < 12            # the list is kept while valid, rebuilt when not


@pytest.mark.parametrize("scale", [1e12, np.inf, np.nan])
def test_a_diverged_configuration_is_refused_not_sampled(scale):
    """Cells stretched to 1e12 L_f (a diverged iterate that loose Newton tolerances accepted,
    found by the fuzzing: 19 TiB of samples) or not finite: OverflowError naming the length,
    before any allocation; the formation hook turns it into the branch's ContinuationError."""
    nodes = random_cells(20, 5.0, seed=2)
    nodes[3] *= scale
    with pytest.raises(OverflowError, match="L_f long in all"):
        NearPairs(lambda p: np.ones(len(p), bool))(nodes, 0.02)
    NearPairs(lambda p: np.ones(len(p), bool))(random_cells(20, 5.0, seed=2), 0.02)   # fine


def test_a_pair_gets_the_same_closest_points_alone_as_in_a_batch():
    """The compiled iteration treats each pair on its own: the floats of a pair do not
    depend on the other pairs of the call (a batched numpy iteration gave this by masks)."""
    nodes = random_cells(120, 3.0, seed=7, bow=0.05)
    pairs, xi = closest_samples(nodes, all_pairs(120), 0.05)
    batch = closest_points(nodes[pairs[:, 0]], nodes[pairs[:, 1]], xi[:, 0], xi[:, 1])
    assert len(pairs) >= 20
    for k in range(0, len(pairs), 7):
        i, j = pairs[k]
        alone = closest_points(nodes[i:i + 1], nodes[j:j + 1], xi[k:k + 1, 0], xi[k:k + 1, 1])
        assert all(a[0] == b[k] for a, b in zip(alone, batch))


def test_closest_samples_are_the_first_least_of_every_sample_pair():
    """The sample pair that starts the closest-point search, against every sample pair
    compared in numpy: the least gap, and the first of equal ones (cell a's samples outer),
    bit for bit."""
    from fenics_fiber.model.contact import _sample_counts
    nodes = random_cells(80, 2.5, seed=3)
    # two equal cells: their samples coincide pairwise (gap 0 at every i = j): the first wins
    nodes[1] = nodes[0]
    counts = _sample_counts(nodes)
    pairs, xi = closest_samples(nodes, all_pairs(80), 0.05)
    assert len(pairs) >= 10 and [0, 1] in pairs.tolist()

    def samples(c):
        return curve_point(np.repeat(nodes[c:c + 1], counts[c], 0),
                           np.arange(counts[c]) / (counts[c] - 1))
    for (a, b), got in zip(pairs, xi):
        pa, pb = samples(a), samples(b)
        gap = np.hypot(*(pb[None, :] - pa[:, None]).transpose(2, 0, 1))
        ia, ib = np.unravel_index(np.argmin(gap), gap.shape)      # the first least
        assert got[0] == ia / (counts[a] - 1) and got[1] == ib / (counts[b] - 1)
    assert xi[pairs.tolist().index([0, 1])].tolist() == [0.0, 0.0]


def test_segments_distance_of_hand_computed_pairs():
    """Crossing, parallel, collinear, touching, point-like and non-finite segment pairs."""
    A0 = np.array([[0, 0], [0, 0], [0, 0], [0, 0], [1, 1], [0, 0], [np.nan, 0]], float)
    A1 = np.array([[2, 2], [2, 0], [1, 0], [1, 0], [1, 1], [1, 0], [1, 0]], float)
    B0 = np.array([[0, 2], [0, 1], [3, 0], [1, 0], [4, 5], [0.5, -2], [0, 1]], float)
    B1 = np.array([[2, 0], [2, 1], [5, 0], [1, 3], [4, 5], [0.5, -1], [1, 1]], float)
    got = segments_distance(A0, A1, B0, B1)
    assert got[:6].tolist() == [0.0, 1.0, 2.0, 0.0, 5.0, 1.0]
    assert np.isnan(got[6])


def test_segments_distance_equals_its_numpy_form():
    """The compiled distance against the same expressions in numpy, on random and degenerate
    pairs (zero length, shared ends, collinear), to 1 ulp: bit for bit on Debian's builds,
    where both call libm's hypot, but another CPU's numpy may vectorise it."""
    def point_segment(P, A, B):
        d = B - A
        t = np.clip(np.einsum("nk,nk->n", P - A, d)
                    / np.maximum(np.einsum("nk,nk->n", d, d), 1e-300), 0.0, 1.0)
        return np.hypot(*(A + t[:, None] * d - P).T)
    rng = np.random.default_rng(5)
    A0, A1, B0, B1 = (rng.normal(size=(400, 2)) * rng.choice([1e-3, 1.0, 10.0], (400, 1))
                      for _ in range(4))
    A1[:20], B1[20:40], B0[40:60] = A0[:20], B0[20:40], A0[40:60]
    A1[60:80], B0[60:80], B1[60:80] = 2 * A0[60:80], -A0[60:80], 3 * A0[60:80]
    da, db, w = A1 - A0, B1 - B0, B0 - A0
    cross = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * db[:, 1] - w[:, 1] * db[:, 0]) / cross
        t = (w[:, 0] * da[:, 1] - w[:, 1] * da[:, 0]) / cross
    crossing = (cross != 0) & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    d = np.min([point_segment(A0, B0, B1), point_segment(A1, B0, B1),
                point_segment(B0, A0, A1), point_segment(B1, A0, A1)], axis=0)
    expected = np.where(crossing, 0.0, d)
    assert 0 < crossing.sum() < 400
    got = segments_distance(A0, A1, B0, B1)
    assert np.array_equal(got == 0, expected == 0)
    assert np.allclose(got, expected, rtol=2.3e-16, atol=0.0)
