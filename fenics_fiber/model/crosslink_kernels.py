"""The cross-links' energy term per Newton iteration, compiled (numba; model/crosslinks.py
calls it): each link's end displacements and rotations, its gap and rotation mismatch, and
its gradient and Hessian with respect to its 18 dofs.

A link k joins end a (e = 0) and end b (e = 1); each end's values are interpolated from the
three nodes of its cell with the P2 basis N[k, e, :] (vertex 0, vertex 1, midpoint), its
dofs the (u_x, u_y, theta) of those nodes, ordered a's nodes then b's. The arithmetic is
written out in the order of the numpy expressions it replaces and compiled without
fast-math. The cosine and sine of the mean rotation are left to numpy (the caller computes
them between `link_rotations` and `link_derivatives`), so that the turned offset is the
same float as numpy's on every CPU numpy runs on.
"""
from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, error_model="numpy")


@_jit
def link_rotations(w, N, blocks, X, rest):
    """Per link (n links): the gap x_b - x_a (n, 2), reference part first (crosslinks._gap),
    the mean rotation less its rest value phi (n,) and the rotation mismatch s (n,), for the
    dof vector w (flat, 3 per block); N (n, 2, 3) the basis at the ends, blocks (n, 2, 3)
    their cells' dof blocks, X (n, 2, 2) their reference positions, rest (n, 4) as
    CrossLinks.rest."""
    n = N.shape[0]
    d = np.empty((n, 2))
    phi = np.empty(n)
    s = np.empty(n)
    for k in range(n):
        ux = np.zeros(2)
        uy = np.zeros(2)
        th = np.zeros(2)
        for e in range(2):
            for j in range(3):
                b = 3 * blocks[k, e, j]
                ux[e] += N[k, e, j] * w[b]
                uy[e] += N[k, e, j] * w[b + 1]
                th[e] += N[k, e, j] * w[b + 2]
        d[k, 0] = (X[k, 1, 0] - X[k, 0, 0]) + (ux[1] - ux[0])
        d[k, 1] = (X[k, 1, 1] - X[k, 0, 1]) + (uy[1] - uy[0])
        phi[k] = (th[0] + th[1]) / 2.0 - rest[k, 2]
        s[k] = th[1] - th[0] - rest[k, 3]
    return d, phi, s


@_jit
def _derivatives(N, Rd0):
    """G = dr/dq (2, 18), c = ds/dq and p = dphi/dq (18,) of one link (N (2, 3) its basis,
    Rd0 (2,) its turned offset)."""
    G = np.zeros((2, 18))
    c = np.zeros(18)
    p = np.zeros(18)
    turn0, turn1 = -Rd0[1], Rd0[0]
    for e in range(2):
        sign = -1.0 if e == 0 else 1.0
        for j in range(3):
            m = 3 * e + j
            signed = N[e, j] * sign
            G[0, 3 * m] = signed
            G[1, 3 * m + 1] = signed
            G[0, 3 * m + 2] = (-0.5 * turn0) * N[e, j]
            G[1, 3 * m + 2] = (-0.5 * turn1) * N[e, j]
            c[3 * m + 2] = signed
            p[3 * m + 2] = 0.5 * N[e, j]
    return G, c, p


@_jit
def link_derivatives(N, d, Rd0, s, k_u, k_t, hessian):
    """Per link: the gradient dE/dq (n, 18) and, if `hessian`, the Hessian d2E/dq2
    (n, 18, 18; else (0, 18, 18)) of E = 1/2 k_u |d - Rd0|^2 + 1/2 k_t s^2, d the gap and
    Rd0 the turned rest offset (n, 2), s the rotation mismatch (n,); the Hessian holds the
    term of the turning offset."""
    n = N.shape[0]
    grad = np.empty((n, 18))
    H = np.empty((n if hessian else 0, 18, 18))
    for k in range(n):
        G, c, p = _derivatives(N[k], Rd0[k])
        r0, r1 = d[k, 0] - Rd0[k, 0], d[k, 1] - Rd0[k, 1]
        for i in range(18):
            grad[k, i] = k_u * (G[0, i] * r0 + G[1, i] * r1) + k_t * c[i] * s[k]
        if hessian:
            turned = r0 * Rd0[k, 0] + r1 * Rd0[k, 1]
            for i in range(18):
                for j in range(18):
                    H[k, i, j] = (k_u * (G[0, i] * G[0, j] + G[1, i] * G[1, j])
                                  + k_t * (c[i] * c[j])
                                  + k_u * (turned * p[i] * p[j]))
    return grad, H
