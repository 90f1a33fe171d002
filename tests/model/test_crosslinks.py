"""The cross-links' energy term (model/crosslinks.py, its compiled kernels in
model/crosslink_kernels.py): the gradient and Hessian against the numpy expressions of the
model and against finite differences of the energy, and a rigid motion costing nothing."""
import numpy as np
import pytest
from petsc4py import PETSc

from fenics_fiber.model.crosslinks import CrossLinks, _gap, _rotate

K_U, K_T = 100.0, 0.3


def links_on_random_cells(rng, n_links=40, n_blocks=120, n_cells=60):
    """Links between random points of random P2 'cells' (three random blocks each)."""
    X = rng.uniform(-2, 2, (n_blocks, 2))
    cells = rng.integers(0, n_blocks, (n_cells, 3))
    links = CrossLinks(X, cells, K_U, K_T, constrained=np.array([0, 1, 2]))
    w0 = rng.normal(0, 0.1, 3 * n_blocks)
    for k in range(n_links):
        a, b = rng.integers(0, n_cells, 2)
        links.add(w0, a, rng.uniform(), b, rng.uniform(), (k, k + 1))
    return links, w0


def numpy_terms(links, w):
    """The model's gradient and Hessian written as numpy expressions (docs/model.md §9):
    r = d - R(phi - phi0) d0, s = dtheta - dtheta0, E = k_u |r|^2 / 2 + k_t s^2 / 2."""
    n = len(links)
    X, u, theta = links.interpolate(w, links.cells, links.xi)
    N = links._links_fixed()[0].reshape(n, 6)
    Rd0 = _rotate(theta.mean(axis=1) - links.rest[:, 2], links.rest[:, :2])
    r = _gap(X, u) - Rd0
    s = theta[:, 1] - theta[:, 0] - links.rest[:, 3]
    signed = N * np.repeat([-1.0, 1.0], 3)
    turn = np.stack([-Rd0[:, 1], Rd0[:, 0]], axis=-1)
    G = np.zeros((n, 2, 18))
    G[:, 0, 0::3] = signed
    G[:, 1, 1::3] = signed
    G[:, :, 2::3] = -0.5 * turn[:, :, None] * N[:, None, :]
    c = np.zeros((n, 18))
    c[:, 2::3] = signed
    p = np.zeros((n, 18))
    p[:, 2::3] = 0.5 * N
    grad = K_U * np.einsum("nki,nk->ni", G, r) + K_T * c * s[:, None]
    H = (K_U * np.einsum("nki,nkj->nij", G, G) + K_T * np.einsum("ni,nj->nij", c, c)
         + K_U * np.einsum("n,ni,nj->nij", (r * Rd0).sum(axis=1), p, p))
    return grad, H


def test_compiled_terms_match_the_numpy_expressions():
    rng = np.random.default_rng(3)
    links, w0 = links_on_random_cells(rng)
    for _ in range(20):
        w = w0 + rng.normal(0, 0.05, w0.shape)
        grad, H = numpy_terms(links, w)
        got_grad, got_H = links._derivatives(w, hessian=True)
        np.testing.assert_allclose(got_grad, grad, rtol=1e-13, atol=1e-13 * abs(grad).max())
        np.testing.assert_allclose(got_H, H, rtol=1e-13, atol=1e-13 * abs(H).max())
        np.testing.assert_array_equal(links.gradient(w)[1], got_grad)


def energy_of(links, w):
    return links.energy(PETSc.Vec().createWithArray(w))


@pytest.mark.parametrize("seed", [0, 1])
def test_gradient_and_hessian_are_the_derivatives_of_the_energy(seed):
    rng = np.random.default_rng(seed)
    links, w0 = links_on_random_cells(rng, n_links=1)
    w = w0 + rng.normal(0, 0.05, w0.shape)
    dofs, grad = links.gradient(w)
    H = links._derivatives(w, hessian=True)[1][0]
    h = 1e-6
    for i, dof in enumerate(dofs[0]):
        step = np.zeros_like(w)
        step[dof] = h
        fd = (energy_of(links, w + step) - energy_of(links, w - step)) / (2 * h)
        assert fd == pytest.approx(grad[0, i], rel=1e-6, abs=1e-7)
        fd_grad = (links.gradient(w + step)[1][0] - links.gradient(w - step)[1][0]) / (2 * h)
        np.testing.assert_allclose(H[:, i], fd_grad, rtol=1e-6, atol=1e-6)


def test_a_rigid_rotation_of_the_links_costs_nothing():
    rng = np.random.default_rng(5)
    links, _ = links_on_random_cells(rng)
    links.reset()
    for k in range(10):     # formed at the reference state
        a, b = rng.integers(0, 60, 2)
        links.add(np.zeros(3 * len(links.X)), a, rng.uniform(), b, rng.uniform(), (k, k + 1))
    alpha = 0.7
    R = np.array([[np.cos(alpha), -np.sin(alpha)], [np.sin(alpha), np.cos(alpha)]])
    w = np.zeros((len(links.X), 3))
    w[:, :2] = links.X @ R.T - links.X
    w[:, 2] = alpha
    assert energy_of(links, w.ravel()) < 1e-24
    assert abs(links.gradient(w.ravel())[1]).max() < 1e-10
