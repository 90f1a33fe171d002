"""The nonlinear problem dolfinx's NewtonSolver solves: the beam residual plus the terms the
solvers add (dead loads, the proximal or inertial term) and the model's energy terms (a
condensed elastic body, cross-links)."""
from __future__ import annotations

import time
from typing import Protocol

import dolfinx.fem.petsc
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc


ROUND_OFF = 1e-3          # x the certificate's displacement_tol: increments below are round-off
ROUND_OFF_ITERATES = 3    # such increments, no longer decreasing, that stop Newton


def largest_difference(comm, a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| over the ranks of the mpi4py communicator comm (a, b: local values)."""
    return comm.allreduce(np.abs(a - b).max(initial=0.0), op=MPI.MAX)


class StoppedSolve(RuntimeError):
    """A Newton solve stopped at an iterate before its own criterion decided: it fails
    there, with the iterations it took (but AtRoundOff)."""


class NonFiniteResidual(StoppedSolve):
    """A Newton iterate whose residual is not finite: the solve cannot recover (every later
    iterate is NaN), so it stops there instead of running out its iterations."""


class LeftPath(StoppedSolve):
    """A Newton iterate farther from the predicted state than the path test allows
    (Continuation._predict_correct): the solve has left the path it continues."""


class AtRoundOff(StoppedSolve):
    """Newton's increments have stopped decreasing far below the certificate's tolerance: the
    iterate is the equilibrium to round-off, and the solve counts as converged there."""


class RoundOffFloor:
    """Stops a Newton solve whose increments stagnate at round-off (the incremental
    criterion's atol can lie below a stiff model's round-off): the last ROUND_OFF_ITERATES
    increments (max |x_k - x_(k-1)| over all ranks) all below ROUND_OFF x displacement_tol
    and the last not below half the one ROUND_OFF_ITERATES - 1 before it raise AtRoundOff."""

    def __init__(self, displacement_tol: float):
        self.tol, self.previous, self.increments = ROUND_OFF * displacement_tol, None, []

    def __call__(self, x: PETSc.Vec):
        current = x.array_r.copy()
        if self.previous is not None:
            self.increments.append(largest_difference(x.getComm().tompi4py(), current,
                                                      self.previous))
        self.previous = current
        last = self.increments[-ROUND_OFF_ITERATES:]
        if len(last) == ROUND_OFF_ITERATES and max(last) < self.tol and \
                last[-1] >= 0.5 * last[0]:
            raise AtRoundOff("Newton's increments stagnate at round-off")


class PathTest:
    """The predictor's path test (Continuation._predict_correct) on each Newton iterate x:
    max |x - x_pred| > bound (over all ranks; x_pred the owned values) raises LeftPath;
    `left` records that it did."""

    def __init__(self, x_pred: np.ndarray, bound: float):
        self.x_pred, self.bound, self.left = x_pred, bound, False

    def __call__(self, x: PETSc.Vec):
        if largest_difference(x.getComm().tompi4py(), x.array_r, self.x_pred) > self.bound:
            self.left = True
            raise LeftPath("the Newton iterate left the path")


class EnergyTerm(Protocol):
    """An energy added to the beam's (model/inclusion.py PortEnergy, model/crosslinks.py)."""

    def add_residual(self, x: PETSc.Vec, b: PETSc.Vec, lam: float):
        """b += the term's gradient at x and load lam (assembled)."""

    def add_jacobian(self, x: PETSc.Vec, A: PETSc.Mat, lam: float):
        """A += the term's Hessian at x and load lam (assembled)."""

    def energy(self, x: PETSc.Vec, lam: float) -> float:
        """The term's energy at x and load lam."""

    def pattern(self):
        """A key of the term's sparsity (the entries it adds to the Jacobian)."""

    def entries(self):
        """(rows, cols): the Jacobian entries the term adds now (what a fresh matrix is
        preallocated for)."""

    def penalised_dofs(self):
        """The dofs a penalty of the term stiffens (left out of the proximal term's scale)."""


class EquilibriumProblem(dolfinx.fem.petsc.NonlinearProblem):
    """Residual F(w) - lam f_ref + mu D (w - anchor) for dolfinx's NewtonSolver.

    The last term is off (mu = 0) except in the proximal iteration (D = identity on free
    dofs) and in implicit dynamics (D = lumped mass on free dofs). `terms`: EnergyTerms whose
    gradients and Hessians are added (their energies enter the state's potential)."""

    def __init__(self, forms, bcs, f_ref: PETSc.Vec | None, terms=(), **kwargs):
        super().__init__(forms.residual, forms.w, bcs, forms.jacobian, **kwargs)
        self.forms = forms
        self.f_ref = f_ref
        self.terms = list(terms)
        self.timing = {"residual": 0.0, "jacobian": 0.0}   # assembly wall seconds
        self.lam = 0.0
        self.mu = 0.0
        self.anchor = None
        self.free_mask = None
        self.metric = None      # D as a vector (free dofs only)
        self._diagonal = None   # work vector for mu D
        self.in_newton = False  # F raises NonFiniteResidual on a non-finite residual
        self.iterate_test = None  # in Newton, called with each iterate (may raise StoppedSolve)
        self.round_off = None     # in Newton, a RoundOffFloor called with each iterate
        self.jacobians = 0      # Jacobians assembled (one per Newton iteration)

    def F(self, x, b):
        """Residual at x into b (dolfinx's callback)."""
        if self.in_newton and self.iterate_test is not None:
            self.iterate_test(x)
        if self.in_newton and self.round_off is not None:
            self.round_off(x)
        t0 = time.perf_counter()
        super().F(x, b)
        if self.f_ref is not None and self.lam != 0.0:
            b.axpy(-self.lam, self.f_ref)
        if self.mu:
            d = x.copy()
            d.axpy(-1.0, self.anchor)
            d.pointwiseMult(d, self.metric)
            b.axpy(self.mu, d)
            d.destroy()
        for term in self.terms:
            term.add_residual(x, b, self.lam)
        self.timing["residual"] += time.perf_counter() - t0
        if self.in_newton and not np.isfinite(b.norm()):     # b.norm(): the same on all ranks
            raise NonFiniteResidual("non-finite residual")

    def J(self, x, A):
        """Jacobian at x into A (dolfinx's callback)."""
        t0 = time.perf_counter()
        self.jacobians += 1
        super().J(x, A)
        for term in self.terms:
            term.add_jacobian(x, A, self.lam)
        if self.mu:
            # one work vector: a temporary Vec per Jacobian (metric * mu) leaked ~1 vector of
            # memory per Newton iteration in long dynamic runs
            if self._diagonal is None:
                self._diagonal = self.metric.duplicate()
            self._diagonal.array[:] = self.mu * self.metric.array
            A.setDiagonal(self._diagonal, addv=PETSc.InsertMode.ADD_VALUES)
            A.assemble()
        self.timing["jacobian"] += time.perf_counter() - t0
