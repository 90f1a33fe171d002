"""Each memory metric against a configuration whose answer is known by hand (docs/metrics.md)."""
import numpy as np
import pytest
from mpi4py import MPI
from scipy.integrate import quad

from fenics_fiber.analysis import metrics as m


def test_excess_length_of_a_sinusoidally_buckled_fiber():
    """contour - chord of u_y = A sin(pi s), s in [0, 1], against the quadrature of
    sqrt(1 + (A pi cos(pi s))^2) - 1, with the beam's own P2 / 2-point Gauss forms."""
    import dolfinx.fem
    import ufl

    from fenics_fiber import compat
    from fenics_fiber.model import beam
    from fenics_fiber.typed_scene import default_section
    n = 32
    pts = np.stack([np.linspace(0, 1, n + 1), np.zeros(n + 1)], axis=1)
    mesh = compat.line_mesh(MPI.COMM_SELF, pts, np.stack([np.arange(n), np.arange(1, n + 1)],
                                                          axis=1))
    forms = beam.build(mesh, default_section("material", EA=1.0, GA=0.5, EI=1e-4),
                       default_section("model", degree=2, quadrature_degree=2,
                                       kinematics="nonlinear"))
    A = 0.05
    x = ufl.SpatialCoordinate(mesh)
    forms.w.interpolate(compat.interpolation_expression(
        ufl.as_vector([0.0, A * ufl.sin(np.pi * x[0]), 0.0]), forms.w.function_space))
    contour = dolfinx.fem.assemble_scalar(compat.form(beam.contour_density(forms.w, mesh)
                                                      * forms.dx))
    exact = quad(lambda s: np.sqrt(1 + (A * np.pi * np.cos(np.pi * s)) ** 2) - 1, 0, 1,
                 epsabs=1e-14)[0]
    assert exact == pytest.approx(np.pi ** 2 * A ** 2 / 4, rel=0.01)     # small-slope check
    assert contour - 1.0 == pytest.approx(exact, rel=1e-4)


def test_annulus_areas_exact_inside_and_clipped_by_the_square():
    edges = m.bin_edges(30.0)
    areas = m.annulus_areas((0.0, 0.0), 1.0, 11.5, edges)
    exact = np.pi * ((1 + edges[1:]) ** 2 - (1 + edges[:-1]) ** 2)
    inner = 1 + edges[1:] < 11.5
    assert areas[inner] == pytest.approx(exact[inner], rel=1e-9)
    assert areas.sum() == pytest.approx(23.0 ** 2 - np.pi, rel=1e-6)    # square minus disk
    assert areas[-1] == 0.0                                             # beyond the corners
    off = m.annulus_areas((3.0, -2.0), 1.0, 11.5, edges)
    assert off.sum() == pytest.approx(23.0 ** 2 - np.pi, rel=1e-6)


def test_areal_density_and_region_mean_by_hand():
    edges = m.bin_edges(2.0)                    # bins [0, .5), [.5, 1), [1, 1.5), [1.5, 2)
    areas = np.array([2.0, 4.0, 5.0, 8.0])
    xi = np.array([0.1, 0.3, 0.2, 0.4, 0.5])
    r = np.array([0.1, 0.4, 0.7, 1.2, 3.0])     # the last fiber is outside every bin
    psi = m.areal_density(xi, r, edges, areas)
    assert psi == pytest.approx([0.4 / 2, 0.2 / 4, 0.4 / 5, 0.0])
    centres = m.bin_centres(edges)
    assert m.region_mean(psi, centres, 1.0) == pytest.approx((0.2 + 0.05) / 2)
    assert m.region_mean(psi, centres, 2.0) == pytest.approx((0.2 + 0.05 + 0.08) / 4)


def _fibers(angle_to_radial, n=400, seed=0):
    rng = np.random.default_rng(seed)
    beta = rng.uniform(0, 2 * np.pi, n)                    # position angle about c
    radius = rng.uniform(1.5, 5.0, n)
    c = np.array([0.3, -0.2])
    mid = c + radius[:, None] * np.stack([np.cos(beta), np.sin(beta)], axis=1)
    a = beta + angle_to_radial(rng, n)
    return np.stack([np.cos(a), np.sin(a)], axis=1) * 0.7, mid, c


def test_order_parameter_radial_circumferential_random():
    for phi, expected in ((lambda g, n: np.zeros(n), 1.0),
                          (lambda g, n: np.full(n, np.pi), 1.0),          # orientation-free
                          (lambda g, n: np.full(n, np.pi / 2), -1.0)):
        chord, mid, c = _fibers(phi)
        assert m.order_parameter(chord, mid, c) == pytest.approx(expected, abs=1e-12)
    chord, mid, c = _fibers(lambda g, n: g.uniform(0, 2 * np.pi, n), n=20000)
    assert abs(m.order_parameter(chord, mid, c).mean()) < 3 / np.sqrt(20000 / 2)
    chord, mid, c = _fibers(lambda g, n: np.full(n, np.pi / 6))
    assert m.order_parameter(chord, mid, c) == pytest.approx(0.5, abs=1e-12)


def test_gradient_of_a_linear_and_a_quadratic_profile():
    r = m.bin_centres(m.bin_edges(4.0))
    assert m.gradient_magnitude(1.0 - 0.3 * r) == pytest.approx(0.3)
    dS = m.gradient_magnitude(r ** 2)
    assert dS[1:-1] == pytest.approx(2 * r[1:-1])          # central differences: exact
    assert m.region_mean(dS, r, 2.0) == pytest.approx(np.mean(dS[:4]))


def test_tension_fraction_and_threshold():
    N = np.array([1e-3, -2e-3, 1e-15, 5e-4, -1e-15])
    L = np.array([1.0, 2.0, 1.0, 0.5, 1.0])
    thr = m.force_threshold(N, 1e-6, 1e-12)
    assert thr == pytest.approx(2e-9)
    inside = np.array([True, True, True, True, False])
    assert m.tension_fraction(N, L, inside, thr) == pytest.approx(1.5 / 4.5)
    assert m.tension_fraction(-N, L, inside, thr) == pytest.approx(2.0 / 4.5)
    # an unstressed state: round-off forces, the floor puts nothing in tension
    noise = np.random.default_rng(1).normal(0, 1e-15, 100)
    assert m.tension_fraction(noise, np.ones(100), np.ones(100, bool),
                              m.force_threshold(noise, 1e-6, 1e-12)) == 0.0


def test_density_of_a_uniform_dilation():
    """Points of a uniform field dilated by lam about c: the density falls by lam^2."""
    s = 0.05
    g = np.arange(-6, 6 + s / 2, s)
    X = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    w = np.full(len(X), s)          # each point carries length s on an s x s cell: 1/s per area
    probe = X[np.hypot(*X.T) < 1.5]
    rho_ref = m.kde_density(X, w, probe).mean()
    assert rho_ref == pytest.approx(1 / s, rel=1e-6)
    lam = 0.8
    rho = m.kde_density(lam * X, w, lam * probe).mean()
    assert rho / rho_ref == pytest.approx(1 / lam ** 2, rel=1e-6)


def test_density_does_not_depend_on_the_chunks(monkeypatch):
    """The probe points taken a few at a time give the values of all at once (to the
    round-off of the order of the sums), and the Gaussian sum of a brute force over every
    point within the cut."""
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, (3000, 2))
    w = rng.uniform(0.5, 1.5, len(X))
    probe = rng.uniform(-0.8, 0.8, (500, 2))
    whole = m.kde_density(X, w, probe)
    monkeypatch.setattr(m, "KDE_CHUNK", 37)
    assert m.kde_density(X, w, probe) == pytest.approx(whole, rel=1e-13)
    d = np.hypot(*(probe[:, None, :] - X[None, :, :]).transpose(2, 0, 1))
    h = m.BANDWIDTH
    kernel = np.where(d <= m.KERNEL_CUT * h, np.exp(-0.5 * (d / h) ** 2), 0.0) / (
        2 * np.pi * h ** 2 * (1 - np.exp(-0.5 * m.KERNEL_CUT ** 2)))
    assert whole == pytest.approx(kernel @ w, rel=1e-12)
    assert whole.min() > 0


def test_heterogeneity_of_a_single_mode_and_a_rigid_shift():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1, 1, (20000, 2))
    box = (-1, 1, -1, 1)
    everywhere = lambda x: np.ones(len(x), bool)          # noqa: E731
    A, n = 0.01, 64
    # a mode that is periodic on the grid: x_j = -1 + 2j/(n-1), period 2 n/(n-1) / 4
    period = 2 * n / (n - 1) / 4
    u = np.stack([A * np.sin(2 * np.pi * (pts[:, 0] + 1) / period), np.zeros(len(pts))], axis=1)
    assert m.heterogeneity(pts, u, everywhere, box, n) == pytest.approx(A ** 2 / 2, rel=0.01)
    shift = np.tile([0.3, -0.1], (len(pts), 1))
    assert m.heterogeneity(pts, shift, everywhere, box, n) == pytest.approx(0.0, abs=1e-20)


def test_incremental_stiffness_of_a_parabola_on_an_uneven_grid():
    Xi = np.array([0.0, 0.1, 0.35, 0.4, 0.9])
    W = 3.0 * Xi ** 2 - 2.0 * Xi + 0.5
    k = m.incremental_stiffness(Xi, W)
    assert np.isnan(k[[0, -1]]).all()
    assert k[1:-1] == pytest.approx(6.0)
    W2 = -1.5 * Xi ** 2 + 4.0                 # softening: k < 0
    assert m.incremental_stiffness(Xi, W2)[1:-1] == pytest.approx(-3.0)
    flat = m.incremental_stiffness([1e-16, -2e-16, 3e-16], [0, 1e-30, 0], min_spacing=1e-9)
    assert np.isnan(flat).all()              # defects at round-off: no derivative


def test_sampling_reproduces_a_quadratic_field_on_p2_cells():
    """Material points along P2 cells interpolate the dofs with the cell's Lagrange basis."""
    X = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.5], [2.0, 1.0], [1.5, 1.0]])
    cells = np.array([[0, 1, 2], [1, 3, 4]])
    f = lambda p: np.stack([p[:, 0] ** 2 - p[:, 1], 3 * p[:, 0] * p[:, 1]], axis=1)  # noqa
    w = np.zeros((len(X), 3))
    w[:, :2] = f(X)
    geo = m.FiberGeometry(X=X, cell_blocks=cells, cell_segment=np.array([0, 1]),
                          seg_blocks=np.array([[0, 1], [1, 3]]), seg_length=np.array(
                              [np.sqrt(2), 1.0]), center=np.array([0.0, 0.0]), radius=0.1,
                          domain_size=10.0, fiber_length=1.0)
    assert geo.sample_displacement(w.ravel()) == pytest.approx(f(geo.sample_X), abs=1e-12)
    assert np.diff(np.sort(geo.sample_X[:, 0][geo.sample_X[:, 1] > 0.999])).max() <= 0.05 + 1e-9
    assert geo.sample_weight.sum() == pytest.approx(np.sqrt(2) + 1.0)
    # chord angles: the reference ones, and after rotating node 3 to (1, 2) (second segment
    # vertical)
    moved = w.copy()
    moved[:, :2] = 0.0
    moved[3, :2] = [-1.0, 1.0]
    st = m.FiberState(moved.ravel(), np.zeros(2), np.zeros(2), np.zeros(2))
    ref, deformed = st.chord_angles(geo)
    assert ref == pytest.approx([np.pi / 4, 0.0])
    assert deformed == pytest.approx([np.pi / 4, np.pi / 2])


def test_annulus_areas_less_another_inclusion():
    # unit disks at 0 and at (3, 0): the annulus 1 <= r < 5 around the first contains the
    # whole second disk (area pi); the annulus 1 <= r < 2 only misses it (touching at r = 2)
    edges = np.array([0.0, 1.0, 4.0])
    full = m.annulus_areas((0.0, 0.0), 1.0, 50.0, edges)
    holed = m.annulus_areas((0.0, 0.0), 1.0, 50.0, edges, holes=[((3.0, 0.0), 1.0)])
    assert holed[0] == pytest.approx(full[0], rel=1e-12)
    assert full[1] - holed[1] == pytest.approx(np.pi, rel=1e-12)
    # the annulus 1 <= r < 3 holds half the second disk's area less its lens beyond r = 3
    half = m.annulus_areas((0.0, 0.0), 1.0, 50.0, np.array([0.0, 2.0]),
                           holes=[((3.0, 0.0), 1.0)])
    lens = m.disk_overlap(np.array([3.0]), 1.0, 3.0)[0]
    assert np.pi * 8 - half[0] == pytest.approx(lens, rel=1e-12)
    # the lens of two unit disks one radius apart: 2 pi / 3 - sqrt(3) / 2
    assert m.disk_overlap(np.array([1.0]), 1.0, 1.0)[0] == pytest.approx(
        2 * np.pi / 3 - np.sqrt(3) / 2, rel=1e-14)
    # a hole of radius 0.5 at distance 3 lies wholly in 2 <= r < 4 around a unit disk
    two = np.array([0.0, 1.0, 3.0])
    small = m.annulus_areas((0.0, 0.0), 1.0, 50.0, two, holes=[((0.0, 3.0), 0.5)])
    assert m.annulus_areas((0.0, 0.0), 1.0, 50.0, two)[1] - small[1] == pytest.approx(
        np.pi / 4, rel=1e-12)


def test_band_between_two_inclusions_and_its_control():
    a, b = (-2.0, 0.0), (2.0, 0.0)
    mid = np.array([[0.0, 0.0], [0.0, 0.9], [0.0, 1.1], [-1.2, 0.0], [-3.5, 0.5], [4.0, 0.0],
                    [5.5, 0.0]])
    assert m.band_mask(mid, a, b, 1.0, 1.0, 1.0).tolist() == [True, True, False, False,
                                                               False, False, False]
    # b of radius 2: the band ends at x = 0, its mirror beyond b runs 4 < x < 5
    assert m.band_mask(mid, a, b, 1.0, 2.0, 1.0).tolist() == [False] * 7
    assert m.band_mask(mid + [[-0.5, 0]] * 7, a, b, 1.0, 2.0, 1.0)[0]
    assert m.band_mask(np.array([[4.5, 0.0], [3.9, 0.0]]), a, b, 1.0, 2.0, 1.0,
                       outside=True).tolist() == [True, False]
    assert m.band_mask(mid, a, b, 1.0, 1.0, 1.0, outside=True).tolist() == [
        False, False, False, False, True, True, False]
    chords = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    assert m.axis_order(chords, (1.0, 0.0)) == pytest.approx([1.0, -1.0, 0.0], abs=1e-15)
    assert m.axis_order(chords, (0.0, 1.0)) == pytest.approx([-1.0, 1.0, 0.0], abs=1e-15)
