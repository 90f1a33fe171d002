"""Cross-links formed between two fibers: stiff welds between material points of two cells,
added to the beam problem as an energy term (docs/model.md section 9).

A link joins the point at reference coordinate xi_a in [0, 1] of cell a with the point xi_b
of cell b; positions, displacements and rotations there are interpolated with the cell's P2
basis (vertex 0, vertex 1, midpoint: the dolfinx local order). At formation it stores its
rest offset d0 = x_b - x_a, the mean rotation phi0 = (theta_a + theta_b)/2 and the relative
rotation dtheta0 = theta_b - theta_a, so it forms stress-free. Its energy is

    E = 1/2 k_u |x_b - x_a - R(phi - phi0) d0|^2 + 1/2 k_t (theta_b - theta_a - dtheta0)^2,

phi the current mean rotation: the offset turns with the joint, so a rigid rotation of the
pair costs nothing. k_u = ratio EA / L_f and k_t = ratio EI / L_f (`link_stiffness`): the
penalty approximation of a rigid weld, with a slip of |force| / k_u. Gradient and Hessian are
exact (the Hessian holds the term of the turning offset), so the tangent stays symmetric and
the certificate applies unchanged. Per Newton iteration the gap, gradient and Hessian
are computed by compiled kernels (model/crosslink_kernels.py).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from fenics_fiber.model.contact import p2_basis

LINK_ARRAYS = ("link_cells", "link_xi", "link_rest", "link_segments", "linked_pairs")


def _gap(X: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x_b - x_a (n, 2) from reference positions and displacements (n, 2, 2), summed as
    (X_b - X_a) + (u_b - u_a): the reference part is the same float at every state, so a
    link's gap is not buried in the round-off of its positions."""
    return (X[:, 1] - X[:, 0]) + (u[:, 1] - u[:, 0])


def _rotate(phi: np.ndarray, d: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=-1)


class CrossLinks:
    """The formed links of one fiber mesh and their energy term for EquilibriumProblem."""

    def __init__(self, X: np.ndarray, cell_blocks: np.ndarray, k_u: float, k_t: float,
                 constrained: np.ndarray):
        """X: (blocks, 2) reference position of each dof block; cell_blocks: (cells, 3) the
        blocks of each P2 cell; k_u, k_t: translational and rotational link stiffness;
        constrained: the Dirichlet dofs (their rows and columns get nothing: the Dirichlet
        data decide them)."""
        self.X, self.cell_blocks, self.k_u, self.k_t = X, cell_blocks, k_u, k_t
        self.free = np.ones(3 * len(X), bool)
        self.free[np.asarray(constrained, dtype=np.int64)] = False
        self.reset()

    def reset(self):
        """No links (the virgin matrix)."""
        self._fixed_for = (None, None)
        self.cells = np.zeros((0, 2), dtype=np.int64)
        self.xi = np.zeros((0, 2))
        self.rest = np.zeros((0, 4))          # d0_x, d0_y, phi0, dtheta0
        self.segments = np.zeros((0, 2), dtype=np.int64)
        self.pairs = np.zeros((0, 2), dtype=np.int64)   # every segment pair ever linked

    def __len__(self) -> int:
        return len(self.cells)

    # -- interpolation --------------------------------------------------------------------
    def _dofs(self, cells: np.ndarray) -> np.ndarray:
        """(n, 18) dofs: (u_x, u_y, theta) of the three nodes of cell a, then of cell b."""
        blocks = self.cell_blocks[cells].reshape(len(cells), 6)
        return (3 * blocks[:, :, None] + np.arange(3)).reshape(len(cells), 18).astype(np.int32)

    def _reference(self, cells: np.ndarray, xi: np.ndarray):
        """Of the points (cells, xi) of link ends a and b: the P2 basis there (n, 2, 3), the
        dof blocks of their cells (n, 2, 3) and their reference positions (n, 2, 2)."""
        N = p2_basis(xi)
        blocks = self.cell_blocks[cells]
        return N, blocks, np.einsum("nej,nejk->nek", N, self.X[blocks])

    @staticmethod
    def _moved(w: np.ndarray, N: np.ndarray, blocks: np.ndarray):
        """Displacements (n, 2, 2) and rotations (n, 2) at those points for the dofs w."""
        W = w.reshape(-1, 3)[blocks]                        # (n, 2, 3, 3)
        return np.einsum("nej,nejk->nek", N, W[..., :2]), np.einsum("nej,nej->ne", N, W[..., 2])

    def _links_fixed(self):
        """(N, blocks, X, dofs) of the current links' ends (`_reference`, `_dofs`), computed
        once per set of links (the arrays are replaced, never changed in place, when links
        form, break or are restored)."""
        if self._fixed_for[0] is not self.cells or self._fixed_for[1] is not self.xi:
            self._fixed = (*self._reference(self.cells, self.xi), self._dofs(self.cells))
            self._fixed_for = (self.cells, self.xi)
        return self._fixed

    def interpolate(self, w: np.ndarray, cells: np.ndarray, xi: np.ndarray):
        """Reference positions (n, 2, 2), displacements (n, 2, 2) and rotations (n, 2) of the
        points (cells, xi) of link ends a and b, for the dof vector w."""
        N, blocks, X = self._reference(cells, xi)
        return (X, *self._moved(w, N, blocks))

    def points(self, w: np.ndarray, cells: np.ndarray, xi: np.ndarray):
        """Deformed positions (n, 2, 2) and rotations (n, 2) of the link end points."""
        X, u, theta = self.interpolate(w, cells, xi)
        return X + u, theta

    def offsets(self, w: np.ndarray, cells: np.ndarray, xi: np.ndarray):
        """x_b - x_a (n, 2; `_gap`) and the rotations (n, 2) of the link ends (cells, xi) for
        the dofs w."""
        X, u, theta = self.interpolate(w, cells, xi)
        return _gap(X, u), theta

    def add(self, w: np.ndarray, cell_a: int, xi_a: float, cell_b: int, xi_b: float,
            segments: tuple[int, int]):
        """Form a stress-free link between two points at the state w."""
        cells, xi = np.array([[cell_a, cell_b]]), np.array([[xi_a, xi_b]])
        d, theta = self.offsets(w, cells, xi)
        rest = np.array([[*d[0], theta[0].mean(), theta[0, 1] - theta[0, 0]]])
        pair = np.sort(np.array([segments]), axis=1)
        self.cells, self.xi = np.vstack([self.cells, cells]), np.vstack([self.xi, xi])
        self.rest = np.vstack([self.rest, rest])
        self.segments = np.vstack([self.segments, pair])
        self.pairs = np.vstack([self.pairs, pair])

    def remove(self, k: int):
        """Break link k (its segment pair stays in `pairs`: it does not form again)."""
        keep = np.arange(len(self)) != k
        self.cells, self.xi = self.cells[keep], self.xi[keep]
        self.rest, self.segments = self.rest[keep], self.segments[keep]

    # -- the energy term ------------------------------------------------------------------
    def _kinematics(self, w: np.ndarray):
        """Per link: gap d (n, 2; `_gap`), turned offset Rd0 (n, 2) and rotation mismatch s
        (n,) (compiled: model/crosslink_kernels.py, the turn by numpy's cosine and sine)."""
        from fenics_fiber.model.crosslink_kernels import link_rotations
        N, blocks, X, _ = self._links_fixed()
        d, phi, s = link_rotations(w, N, blocks, X, self.rest)
        return d, _rotate(phi, self.rest[:, :2]), s

    def _derivatives(self, w: np.ndarray, hessian: bool):
        """Per link: the gradient dE/dq (n, 18) and, if `hessian`, the Hessian (n, 18, 18)."""
        from fenics_fiber.model.crosslink_kernels import link_derivatives
        d, Rd0, s = self._kinematics(w)
        return link_derivatives(self._links_fixed()[0], d, Rd0, s, self.k_u, self.k_t,
                                hessian)

    def forces(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Force (n, 2; EA units) and moment (n,; EA L_f) each link exerts on its end b:
        -dE/dx_b and -dE/dtheta_b (the moment holds the couple of the turning offset)."""
        d, Rd0, s = self._kinematics(w)
        r = d - Rd0
        turn = np.stack([-Rd0[:, 1], Rd0[:, 0]], axis=-1)
        return -self.k_u * r, 0.5 * self.k_u * (r * turn).sum(axis=1) - self.k_t * s

    def energy(self, x: PETSc.Vec, lam: float = 0.0) -> float:
        """Stored energy of all links at the state x."""
        if not len(self):
            return 0.0
        d, Rd0, s = self._kinematics(x.array_r)
        r = d - Rd0
        return float(0.5 * (self.k_u * (r * r).sum() + self.k_t * (s * s).sum()))

    def gradient(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dofs, dE/dq) per link, (n, 18) each, Dirichlet dofs included (reactions)."""
        return self._links_fixed()[3], self._derivatives(w, hessian=False)[0]

    def add_residual(self, x: PETSc.Vec, b: PETSc.Vec, lam: float = 0.0):
        """b += dE/dq on the free dofs."""
        if not len(self):
            return
        dofs, grad = self.gradient(x.array_r)
        grad[~self.free[dofs]] = 0.0
        b.setValues(dofs.ravel(), grad.ravel(),
                    addv=PETSc.InsertMode.ADD_VALUES)
        b.assemble()

    def add_jacobian(self, x: PETSc.Vec, A: PETSc.Mat, lam: float = 0.0):
        """A += d2E/dq2 on the free rows and columns."""
        if not len(self):
            return
        H = self._derivatives(x.array_r, hessian=True)[1]
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        dofs = self._links_fixed()[3]
        dofs = np.where(self.free[dofs], dofs, -1)   # PETSc skips negative rows and columns
        # one block per link, added in link order (as one setValues per link would)
        A.setValuesRCV(dofs, dofs, H, addv=PETSc.InsertMode.ADD_VALUES)
        A.assemble()

    def entries(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the entries add_jacobian adds: each link's free dofs, pairwise."""
        dofs = self._links_fixed()[3]
        rows = np.repeat(dofs, 18, axis=1).ravel()
        cols = np.tile(dofs, (1, 18)).ravel()
        keep = self.free[rows] & self.free[cols]
        return rows[keep], cols[keep]

    def penalised_dofs(self) -> np.ndarray:
        """The dofs of the linked cells."""
        return self._links_fixed()[3].ravel()

    def pattern(self) -> bytes:
        """The linked cell pairs: the entries the links add to the Jacobian."""
        return self.cells.tobytes()

    # -- state files ----------------------------------------------------------------------
    def arrays(self) -> dict:
        """The links, for a state file."""
        return dict(zip(LINK_ARRAYS, (self.cells.copy(), self.xi.copy(), self.rest.copy(),
                                      self.segments.copy(), self.pairs.copy())))

    def restore(self, arrays: dict, n_cells: int):
        """Set the links from a state file's arrays (none: no links), checked."""
        if not any(k in arrays for k in LINK_ARRAYS):
            self.reset()
            return
        shapes = {"link_cells": 2, "link_xi": 2, "link_rest": 4, "link_segments": 2,
                  "linked_pairs": 2}
        n = len(arrays.get("link_cells", ()))
        for name, width in shapes.items():
            a = arrays.get(name)
            if a is None or a.ndim != 2 or a.shape[1] != width or \
                    (name != "linked_pairs" and len(a) != n):
                raise ValueError(f"{name}: missing or of the wrong shape")
        cells, xi = arrays["link_cells"], arrays["link_xi"]
        if n and (cells.min() < 0 or cells.max() >= n_cells or xi.min() < 0 or xi.max() > 1
                  or not np.all(np.isfinite(arrays["link_rest"]))):
            raise ValueError("link_cells/link_xi: a link outside the mesh")
        self.cells, self.xi = cells.astype(np.int64), xi.astype(float)
        self.rest = arrays["link_rest"].astype(float)
        self.segments = arrays["link_segments"].astype(np.int64)
        self.pairs = arrays["linked_pairs"].astype(np.int64)
