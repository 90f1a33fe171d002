"""The nonlinear problem dolfinx's NewtonSolver solves: the beam residual plus the terms the
solvers add (dead loads, the proximal or inertial term, a condensed elastic body)."""
from __future__ import annotations

import time

import dolfinx.fem.petsc
from petsc4py import PETSc


class EquilibriumProblem(dolfinx.fem.petsc.NonlinearProblem):
    """Residual F(w) - lam f_ref + mu D (w - anchor) for dolfinx's NewtonSolver.

    The last term is off (mu = 0) except in the proximal iteration (D = identity on free
    dofs) and in implicit dynamics (D = lumped mass on free dofs). `ports` = (dofs, S, target)
    adds the linear port energy 1/2 (w[dofs] - target(lam))^T S (w[dofs] - target(lam)) of a
    condensed elastic body (the compliant inclusion)."""

    def __init__(self, forms, bcs, f_ref: PETSc.Vec | None, ports=None, **kwargs):
        super().__init__(forms.residual, forms.w, bcs, forms.jacobian, **kwargs)
        self.forms = forms
        self.f_ref = f_ref
        self.ports = ports
        self.timing = {"residual": 0.0, "jacobian": 0.0}   # assembly wall seconds
        self.lam = 0.0
        self.mu = 0.0
        self.anchor = None
        self.free_mask = None
        self.metric = None      # D as a vector (free dofs only)
        self._diagonal = None   # work vector for mu D

    def F(self, x, b):
        """Residual at x into b (dolfinx's callback)."""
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
        if self.ports is not None:
            dofs, S, target = self.ports
            b.setValues(dofs, S @ (x.getValues(dofs) - target(self.lam)),
                        addv=PETSc.InsertMode.ADD_VALUES)
            b.assemble()
        self.timing["residual"] += time.perf_counter() - t0

    def J(self, x, A):
        """Jacobian at x into A (dolfinx's callback)."""
        t0 = time.perf_counter()
        super().J(x, A)
        if self.ports is not None:
            dofs, S, _ = self.ports
            A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            A.setValues(dofs, dofs, S, addv=PETSc.InsertMode.ADD_VALUES)
            A.assemble()
        if self.mu:
            # one work vector: a temporary Vec per Jacobian (metric * mu) leaked ~1 vector of
            # memory per Newton iteration in long dynamic runs
            if self._diagonal is None:
                self._diagonal = self.metric.duplicate()
            self._diagonal.array[:] = self.mu * self.metric.array
            A.setDiagonal(self._diagonal, addv=PETSc.InsertMode.ADD_VALUES)
            A.assemble()
        self.timing["jacobian"] += time.perf_counter() - t0
