"""Stability of an equilibrium from one symmetric factorisation of its tangent stiffness K.

`TangentFactor.factor(K)` factorises K = L D L^T once; that factorisation serves
- the inertia: the number of negative eigenvalues (negative pivots, Sylvester's law);
- the Newton correction |K^-1 r| (the certificate's distance to the equilibrium);
- the eigenpairs nearest zero: SLEPc Krylov-Schur with a shift-invert transform about 0 whose
  linear solver is that same factorisation (no second factorisation).
Serial: PETSc's own Cholesky with AMD ordering (its inertia agreed with MUMPS' pivoted LDL^T
on every indefinite and near-singular tangent tried, at a fraction of the cost); on several
ranks: MUMPS LDL^T. The same code path on any number of ranks.

Dirichlet rows of K (an exact unit vector each) get the diagonal 2 max|diag K|, above every
eigenvalue of the free block's lower end (lambda_min <= min K_ii), so no constrained dof is
mistaken for the lowest mode; their eigenvalues are positive, so the inertia is unchanged.
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
import scipy.sparse
from mpi4py import MPI
from petsc4py import PETSc
from slepc4py import SLEPc

from fenics_fiber import signals

CERTIFICATE_METHOD = ("one LDL^T factorisation of the tangent (PETSc Cholesky, AMD; MUMPS on "
                      "several ranks): inertia, Newton correction, lowest eigenpair (SLEPc "
                      "Krylov-Schur, shift-invert on that factorisation)")
EIGEN_TOL = 1e-12         # relative tolerance of the eigenvalues (SLEPc convergence test)
EIGEN_MAX_IT = 1000       # Krylov-Schur restarts
EXTRA_VECTORS = 5         # subspace size = requested pairs + this (5 solves a restart)


class TangentFactor:
    """One factorisation of the tangent per state: inertia, K^-1 r and the lowest modes."""

    def __init__(self, comm, constrained: np.ndarray):
        """`constrained`: local indices (owned rows) of the Dirichlet dofs."""
        self.comm = comm
        self.constrained = constrained
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("cholesky")
        self.serial = comm.size == 1
        if self.serial:
            pc.setFactorSolverType("petsc")
            pc.setFactorOrdering("amd")
            pc.setFactorShift(PETSc.Mat.FactorShiftType.NONE, 0.0)
        else:
            pc.setFactorSolverType("mumps")
        self.A: PETSc.Mat | None = None
        self.negative: int | None = None

    def factor(self, A: PETSc.Mat) -> int:
        """Factorise K (its Dirichlet diagonal is raised in place, see the module docstring);
        returns the number of negative eigenvalues."""
        diag = A.getDiagonal()
        values = diag.array
        big = self.comm.allreduce(float(np.abs(values).max()) if values.size else 0.0,
                                  op=MPI.MAX)
        values[self.constrained] = 2.0 * big if big > 0 else 1.0
        A.setDiagonal(diag, addv=PETSc.InsertMode.INSERT_VALUES)
        diag.destroy()
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.ksp.setOperators(A)
        pc = self.ksp.getPC()
        if not self.serial:
            pc.setFactorSetUpSolverType()
            F = pc.getFactorMatrix()
            F.setMumpsIcntl(13, 1)   # no ScaLAPACK on the root node: INFOG(12) exact
            F.setMumpsIcntl(24, 1)   # null pivot detection instead of failure at singular K
        pc.setUp()
        F = pc.getFactorMatrix()
        self.negative = int(F.getInertia()[0] if self.serial else F.getMumpsInfog(12))
        self.A = A
        return self.negative

    def correction(self, r: PETSc.Vec) -> float:
        """max |K^-1 r| with the last factorisation: the Newton correction, i.e. the
        estimated distance of the state to the equilibrium."""
        d = r.duplicate()
        self.ksp.solve(r, d)
        value = d.norm(PETSc.NormType.INFINITY)
        d.destroy()
        return value

    def lowest(self, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The k algebraically lowest eigenpairs of the last factorised K (free dofs).

        Computes the (negative + k) eigenvalues nearest zero and returns the k lowest of them
        ascending: with no negative eigenvalue these are the k lowest; otherwise the lowest
        of those (not provably the global minimum). Vectors: local owned entries, zero on
        constrained dofs, sign fixed by their largest entry (positive), so a result does not
        depend on the start vector or the number of ranks."""
        A = self.A
        if A is None:
            raise RuntimeError("lowest() needs factor() first")
        n = A.getSize()[0] - self.comm.allreduce(len(self.constrained))
        nev = min(self.negative + k, n)
        v0 = A.createVecRight()
        lo, hi = v0.getOwnershipRange()
        v0.array[:] = _hashed(np.arange(lo, hi))      # a fixed function of the global index
        if nev <= 0 or not self._usable(v0):  # every dof constrained, or factors that are not
            v0.destroy()                      # finite (a diverged iterate): no eigenpair
            return np.zeros(0), np.zeros((A.getLocalSize()[0], 0))
        eps = self._eigensolver(nev, v0)
        try:
            with signals.held():
                eps.solve()
        except PETSc.Error:
            # a tangent the solve cannot handle (singular, not finite): no eigenpair, so no
            # state of it is certified stable. An EPS whose solve stopped midway keeps SLEPc's
            # work matrices checked out and refuses destroy() (error 58): it is dropped.
            with contextlib.suppress(PETSc.Error):
                eps.destroy()
            return np.zeros(0), np.zeros((A.getLocalSize()[0], 0))
        finally:
            v0.destroy()
        pairs = []
        for i in range(eps.getConverged()):
            v = A.createVecRight()
            lam = eps.getEigenpair(i, v).real
            if np.isfinite(lam):
                pairs.append((lam, self._normalised(v.array.copy())))
            v.destroy()
        eps.destroy()
        pairs.sort(key=lambda p: p[0])
        pairs = pairs[:k]
        vals = np.array([p[0] for p in pairs])
        vecs = np.column_stack([p[1] for p in pairs]) if pairs else \
            np.zeros((A.getLocalSize()[0], 0))
        return vals, vecs

    def _eigensolver(self, nev: int, v0: PETSc.Vec) -> SLEPc.EPS:
        """Krylov-Schur for the nev eigenvalues nearest 0 of K, shift-invert about 0 on the
        existing factorisation, started from v0."""
        A = self.A
        eps = SLEPc.EPS().create(self.comm)
        eps.setOperators(A)
        eps.setProblemType(SLEPc.EPS.ProblemType.HEP)
        eps.setDimensions(nev, min(nev + EXTRA_VECTORS, A.getSize()[0]))
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTarget(0.0)
        eps.setTolerances(EIGEN_TOL, EIGEN_MAX_IT)
        st = eps.getST()
        st.setType("sinvert")
        st.setShift(0.0)
        # SLEPc's own solver applies our factors through a shell preconditioner: SLEPc resets
        # its solver after each solve, and ours keeps its ordering and symbolic factorisation
        inner = st.getKSP()
        inner.setType("preonly")
        inner.getPC().setType("python")
        inner.getPC().setPythonContext(_FactorSolve(self.ksp))
        eps.setInitialSpace([v0])
        return eps

    def _usable(self, probe: PETSc.Vec) -> bool:
        """Whether K and its factors are finite: K's norm and one solve of `probe`."""
        if not math.isfinite(self.A.norm()):
            return False
        out = probe.duplicate()
        try:
            self.ksp.solve(probe, out)
            ok = math.isfinite(out.norm())
        except PETSc.Error:
            ok = False
        out.destroy()
        return ok

    def _normalised(self, v: np.ndarray) -> np.ndarray:
        """v with zero constrained entries, unit 2-norm, positive largest entry (ties: the
        lowest-ranked one)."""
        v[self.constrained] = 0.0
        i = int(np.argmax(np.abs(v))) if v.size else 0
        peaks = self.comm.allgather((float(abs(v[i])), float(v[i])) if v.size else (0.0, 0.0))
        sign = 1.0 if max(peaks, key=lambda p: p[0])[1] >= 0 else -1.0
        norm = np.sqrt(self.comm.allreduce(float(v @ v)))
        return v * (sign / norm if norm > 0 else 1.0)

    def destroy(self):
        """Free the factorisation."""
        self.ksp.destroy()


class _FactorSolve:
    """A petsc4py python preconditioner applying an existing factorisation (y = K^-1 x)."""

    def __init__(self, ksp: PETSc.KSP):
        self.ksp = ksp

    def apply(self, pc, x, y):
        """y = K^-1 x (petsc4py's python-preconditioner callback)."""
        self.ksp.solve(x, y)


def _hashed(i: np.ndarray) -> np.ndarray:
    """Pseudo-random numbers in [-0.5, 0.5) from global indices (partition independent)."""
    x = np.sin(i.astype(float) * 12.9898 + 78.233) * 43758.5453
    return x - np.floor(x) - 0.5


def to_scipy(A: PETSc.Mat) -> scipy.sparse.csr_matrix:
    """A PETSc AIJ matrix as scipy CSR (serial)."""
    indptr, indices, data = A.getValuesCSR()
    return scipy.sparse.csr_matrix((data, indices, indptr), shape=A.getSize())
