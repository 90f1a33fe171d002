"""Joints of the network that can rupture (`mechanisms.rupture.applies_to = "all"`).

At a split joint node (network/mesh.py build_model) every segment end is a mesh vertex of its
own, at the node's position; every two ends of one node are welded by a linear penalty term

    E = 1/2 k_u |u_b - u_a|^2 + 1/2 k_t (theta_b - theta_a)^2,

exact for coincident points (a rigid rotation of the joint moves both ends alike), with
k_u = ratio EA / L_f, k_t = ratio EI / L_f (`mechanisms.formation.link_stiffness`): the weld's
slip is |force| / k_u. A released end loses its welds; the other ends of the node stay welded
to one another. The end's forces are those its own segment exerts on it (the beam's internal
force at its vertex): axial N (tension > 0) along the end cell's deformed chord, shear V
across it, moment M. A piece of the network that a release cuts free of every support (the
inclusions, a clamped edge) carries no load and would only drift: it is held where it was cut
free, every dof of its cells by a spring of stiffness k_u (k_t for rotations) to its value
then, which carries no force. docs/model.md section 10.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from petsc4py import PETSc

JOINT_MEASURES = ("joint_ends_released", "detached_segments")


class JointWelds:
    """The welds of the split joints and their energy term for EquilibriumProblem."""

    def __init__(self, node: np.ndarray, segment: np.ndarray, block: np.ndarray,
                 far: np.ndarray, k_u: float, k_t: float, constrained: np.ndarray,
                 pieces: tuple):
        """Per segment end at a split joint (E,): its node, segment, dof block and the block
        of the other vertex of its end cell; k_u, k_t: weld stiffness; constrained: the
        Dirichlet dofs (their rows and columns get nothing); pieces = (cell_blocks (cells, 3),
        cell_segment (cells,), seg_blocks (segments, 2), supported blocks): what finds and
        holds a piece cut free."""
        self.node, self.segment, self.block, self.far = node, segment, block, far
        self.k = np.array([k_u, k_u, k_t])
        self.cell_blocks, self.cell_segment, self.seg_blocks, supported = pieces
        n_blocks = int(self.cell_blocks.max()) + 1
        self.supported = np.zeros(n_blocks, bool)
        self.supported[np.asarray(supported, dtype=np.int64)] = True
        self.free = np.ones(3 * n_blocks, bool)
        self.free[np.asarray(constrained, dtype=np.int64)] = False
        self._csr = None          # (pattern, CSR of the Hessian's rows): add_jacobian's cache
        pairs = [(i, j) for n in np.unique(node) for i in np.flatnonzero(node == n)
                 for j in np.flatnonzero(node == n) if i < j]
        self.pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self.reset()

    def reset(self):
        """Every end welded, nothing held (the virgin matrix)."""
        self.active = np.ones(len(self.node), bool)
        self.held = np.zeros(0, dtype=np.int64)           # dofs held ...
        self.anchor = np.zeros(0)                         # ... at these values

    def welds(self) -> np.ndarray:
        """(w, 2) the ends of the active welds."""
        return self.pairs[self.active[self.pairs].all(axis=1)]

    def welded(self) -> np.ndarray:
        """(E,) whether each end is still welded to another."""
        out = np.zeros(len(self.node), bool)
        out[self.welds().ravel()] = True
        return out

    def release(self, end: int, w: np.ndarray) -> list[int]:
        """Release segment end `end` from its joint at state w; hold a piece it cuts free
        of every support where it is. Returns the segments of that piece."""
        self.active[end] = False
        seg = np.arange(len(self.seg_blocks))
        loose = seg[~self._supported_segments()]
        loose = loose[~np.isin(loose, self.detached())]
        if loose.size:
            dofs = np.unique(3 * self.cell_blocks[np.isin(self.cell_segment, loose)].ravel()
                             [:, None] + np.arange(3)).astype(np.int64)
            self.held = np.concatenate([self.held, dofs])
            self.anchor = np.concatenate([self.anchor, w[dofs]])
        return loose.tolist()

    def _supported_segments(self) -> np.ndarray:
        """(segments,) whether each segment is joined, through cells and welds, to a
        supported block."""
        n = len(self.supported)
        cells = self.cell_blocks
        edges = np.concatenate([cells[:, :2], cells[:, ::2], self.block[self.welds()]])
        graph = scipy.sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                                        shape=(n, n))
        labels = scipy.sparse.csgraph.connected_components(graph, directed=False)[1]
        good = np.unique(labels[self.supported])
        return np.isin(labels[self.seg_blocks[:, 0]], good)

    def detached(self) -> np.ndarray:
        """The segments held because a release cut them free."""
        if not self.held.size:
            return np.zeros(0, dtype=np.int64)
        cells = np.isin(3 * self.cell_blocks[:, 0], self.held)
        return np.unique(self.cell_segment[cells])

    # -- the energy term ------------------------------------------------------------------
    def _dofs(self) -> tuple[np.ndarray, np.ndarray]:
        """(w, 3) dofs of end a and of end b of every active weld."""
        w = self.welds()
        dofs = 3 * self.block[w][:, :, None] + np.arange(3)
        return dofs[:, 0], dofs[:, 1]

    def _held_k(self) -> np.ndarray:
        return self.k[self.held % 3]

    def energy(self, x: PETSc.Vec, lam: float = 0.0) -> float:
        """Stored energy of the welds and the holding springs at the state x."""
        a, b = self._dofs()
        d = x.array_r[b] - x.array_r[a]
        h = x.array_r[self.held] - self.anchor
        return float(0.5 * ((self.k * d * d).sum() + (self._held_k() * h * h).sum()))

    def add_residual(self, x: PETSc.Vec, b_vec: PETSc.Vec, lam: float = 0.0):
        """b += dE/dq on the free dofs."""
        a, b = self._dofs()
        if not len(a) and not self.held.size:
            return
        with np.errstate(invalid="ignore", over="ignore"):     # a diverged Newton iterate
            f = self.k * (x.array_r[b] - x.array_r[a])
            h = self._held_k() * (x.array_r[self.held] - self.anchor)
        dofs = np.concatenate([a.ravel(), b.ravel(), self.held])
        vals = np.concatenate([-f.ravel(), f.ravel(), h])
        keep = self.free[dofs]
        b_vec.setValues(dofs[keep].astype(np.int32), vals[keep],
                        addv=PETSc.InsertMode.ADD_VALUES)
        b_vec.assemble()

    def _hessian(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, cols, values) of d2E/dq2 (constant) on the free rows and columns."""
        a, b = self._dofs()
        k = np.broadcast_to(self.k, a.shape).ravel()
        a, b = a.ravel(), b.ravel()
        rows = np.concatenate([a, b, a, b, self.held])
        cols = np.concatenate([a, b, b, a, self.held])
        vals = np.concatenate([k, k, -k, -k, self._held_k()])
        keep = self.free[rows] & self.free[cols]
        return rows[keep], cols[keep], vals[keep]

    def entries(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the entries add_jacobian adds."""
        return self._hessian()[:2]

    def add_jacobian(self, x: PETSc.Vec, A: PETSc.Mat, lam: float = 0.0):
        """A += d2E/dq2 (constant) on the free rows and columns, in one insertion (its CSR
        rows are kept while the welds and held dofs stay the same)."""
        key = self.pattern()
        if self._csr is None or self._csr[0] != key:
            rows, cols, vals = self._hessian()
            used, local = np.unique(rows, return_inverse=True)
            csr = scipy.sparse.csr_matrix((vals, (local, cols)),
                                          shape=(len(used), len(self.free)))
            self._csr = (key, csr.indptr.astype(np.int32), csr.indices.astype(np.int32),
                         csr.data, used.astype(np.int32))
        _, indptr, indices, data, used = self._csr
        if not len(used):
            return
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        A.setValuesIJV(indptr, indices, data, addv=PETSc.InsertMode.ADD_VALUES, rowmap=used)
        A.assemble()

    def penalised_dofs(self) -> np.ndarray:
        """The dofs of the welded ends and of the held pieces."""
        return np.concatenate([d.ravel() for d in self._dofs()] + [self.held])

    def pattern(self) -> bytes:
        """Which ends are welded and which dofs held: the entries the term adds."""
        return self.active.tobytes() + self.held.tobytes()

    # -- the rupture criterion ------------------------------------------------------------
    def end_forces(self, fint: np.ndarray, w: np.ndarray, X: np.ndarray) -> np.ndarray:
        """(E, 3) axial force N, shear V and moment M that each end's segment carries there,
        from the beam's internal force fint (dofs) at state w; X: (blocks, 2) reference
        positions."""
        u = w.reshape(-1, 3)[:, :2]
        chord = (X[self.far] + u[self.far]) - (X[self.block] + u[self.block])
        t = chord / np.hypot(*chord.T)[:, None]
        n = np.stack([-t[:, 1], t[:, 0]], axis=1)
        f = fint.reshape(-1, 3)[self.block]
        return np.stack([-(f[:, :2] * t).sum(axis=1), -(f[:, :2] * n).sum(axis=1),
                         -f[:, 2]], axis=1)

    # -- state files ----------------------------------------------------------------------
    def arrays(self) -> dict:
        """The welded ends and the held dofs, for a state file."""
        return {"joint_end_active": self.active.astype(np.int8),
                "joint_held_dofs": self.held.copy(), "joint_held_values": self.anchor.copy()}

    def restore(self, arrays: dict):
        """Set the welded ends and held dofs from a state file's arrays (none: the virgin
        matrix), checked."""
        if "joint_end_active" not in arrays:
            self.reset()
            return
        a = np.asarray(arrays["joint_end_active"])
        held = np.asarray(arrays.get("joint_held_dofs", np.zeros(0)))
        values = np.asarray(arrays.get("joint_held_values", np.zeros(0)), float)
        if a.shape != self.active.shape or not np.isin(a, (0, 1)).all():
            raise ValueError("joint_end_active: of the wrong shape or not 0/1")
        if held.ndim != 1 or held.shape != values.shape or (held.size and (
                held.min() < 0 or held.max() >= len(self.free))) \
                or not np.isfinite(values).all():
            raise ValueError("joint_held_dofs, joint_held_values: of the wrong shape or range")
        self.active, self.held, self.anchor = a.astype(bool), held.astype(np.int64), values

    def measures(self) -> dict:
        """How many segment ends have been released so far, and how many segments cut
        free."""
        return {"joint_ends_released": int((~self.active).sum()),
                "detached_segments": len(self.detached())}
