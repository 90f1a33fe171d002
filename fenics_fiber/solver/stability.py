"""Stability of an equilibrium from its tangent stiffness K (symmetric, Dirichlet rows = identity).

- inertia: the number of negative eigenvalues of K from a MUMPS LDL^T factorisation
  (INFOG(12)); works in parallel and costs one symmetric factorisation.
- lowest_modes: the eigenvalues nearest zero and their eigenvectors on the free dofs (scipy,
  serial), used to locate critical points and to leave unstable states.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
from petsc4py import PETSc

V0_SEED = 20261216      # seed of the Lanczos start vector (results must not depend on history)


class InertiaCounter:
    """Counts negative eigenvalues of a matrix with a reusable MUMPS Cholesky (LDL^T) solver."""

    def __init__(self, comm):
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("cholesky")
        pc.setFactorSolverType("mumps")

    def negative_eigenvalues(self, A: PETSc.Mat) -> int:
        """The number of negative eigenvalues of symmetric A (LDL^T inertia, MUMPS INFOG(12))."""
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.ksp.setOperators(A)
        pc = self.ksp.getPC()
        pc.setFactorSetUpSolverType()
        F = pc.getFactorMatrix()
        F.setMumpsIcntl(13, 1)   # no ScaLAPACK on the root node: INFOG(12) exact in parallel
        F.setMumpsIcntl(24, 1)   # null pivot detection instead of failure at singular K
        pc.setUp()
        return int(F.getMumpsInfog(12))

    def correction(self, r: PETSc.Vec) -> float:
        """max |K^-1 r| with the factorisation of the last negative_eigenvalues call: the
        Newton correction, i.e. the estimated distance of the state to the equilibrium."""
        d = r.duplicate()
        self.ksp.solve(r, d)
        value = d.norm(PETSc.NormType.INFINITY)
        d.destroy()
        return value

    def destroy(self):
        """Free the factorisation."""
        self.ksp.destroy()


def to_scipy(A: PETSc.Mat) -> scipy.sparse.csr_matrix:
    """A PETSc AIJ matrix as scipy CSR (serial)."""
    indptr, indices, data = A.getValuesCSR()
    return scipy.sparse.csr_matrix((data, indices, indptr), shape=A.getSize())


def lowest_modes(A: PETSc.Mat, free: np.ndarray, k: int = 1, negative: int | None = None):
    """The k algebraically lowest eigenpairs of K restricted to the free dofs `free`.

    Returns (values ascending, vectors in full numbering with zeros on constrained dofs).
    Dense up to 400 free dofs (cheaper than Lanczos there; dense eigh at 1,500 dofs costs
    ~0.5 s a state). Above, shift-invert Lanczos about sigma = 0-: with no
    negative eigenvalue (`negative` = 0, from the inertia) the k eigenvalues just above sigma
    are the lowest; otherwise the negative + k eigenvalues nearest zero are computed and the
    lowest returned (the lowest of those, not provably the global minimum).
    """
    K = to_scipy(A)[free][:, free]
    n = K.shape[0]
    k = min(k, n)
    if n <= 400:
        vals, vecs = np.linalg.eigh(K.toarray())
        vals, vecs = vals[:k], vecs[:, :k]
    else:
        scale = abs(K.diagonal()).max()
        sigma = -1e-12 * scale
        # a fixed start vector: ARPACK's own random one depends on how many solves the
        # process made before, so a resumed run would see other eigenvector signs and round-off
        v0 = np.random.default_rng(V0_SEED).standard_normal(n)
        if negative:
            vals, vecs = scipy.sparse.linalg.eigsh(K.tocsc(), k=min(negative + k, n - 1),
                                                   sigma=sigma, which="LM", v0=v0)
        else:
            vals, vecs = scipy.sparse.linalg.eigsh(K.tocsc(), k=k, sigma=sigma, which="LA",
                                                   v0=v0)
        order = np.argsort(vals)[:k]
        vals, vecs = vals[order], vecs[:, order]
    full = np.zeros((A.getSize()[0], len(vals)))
    full[free] = vecs
    return vals, full
