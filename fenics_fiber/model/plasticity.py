"""Axial elastoplasticity of the fibers: linear isotropic hardening, return mapping at the Gauss
points, internal variables committed only at accepted (converged, certified) states.

Per unit reference length, with axial strain eps, committed plastic strain ep_n and committed
accumulated plastic strain a_n (quadrature functions), yield force N_y = EA eps_y, hardening
modulus H (force units):
    trial force   N_tr = EA (eps - ep_n)
    yield excess  f = N_tr - (N_y + H a_n)        (tension_only)
                  f = |N_tr| - (N_y + H a_n)      (otherwise)
    increment     dg = max(f, 0) / (EA + H),  ep = ep_n + dg sign(N_tr),  a = a_n + dg
This closed-form return mapping is exact for linear hardening. The step minimises the
incremental potential
    W(eps) = 1/2 EA (eps - ep)^2 + 1/2 H a^2 + N_y (a - a_n)   (+ shear and bending),
whose derivative is the axial force N = EA (eps - ep) and whose second derivative is the
consistent tangent (EA H / (EA + H) while yielding): the tangent stays symmetric, so the
certificate (inertia, lowest eigenpair) applies unchanged. The stored energy is
1/2 EA (eps - ep)^2 + 1/2 H a^2; the dissipated energy is N_y a (integrated over the fibers).
"""
from __future__ import annotations

import dolfinx.fem
import ufl

from fenics_fiber import compat

PLASTIC_MEASURES = ("plastic_elongation", "yielded_length", "dissipated_energy")


class AxialPlasticity:
    """The internal variables of one mesh and the UFL terms they enter."""

    def __init__(self, mesh, EA, params: dict, quadrature_degree: int):
        """EA: the dolfinx Constant of the axial stiffness; params: the scene's
        [mechanisms.plasticity] table."""
        self.Q = compat.quadrature_space(mesh, quadrature_degree)
        self.degree = quadrature_degree
        self.ep_n = dolfinx.fem.Function(self.Q, name="plastic_strain")
        self.a_n = dolfinx.fem.Function(self.Q, name="accumulated_plastic_strain")
        self.EA = EA
        self.N_y = EA * params["yield_strain"]
        self.H = EA * params["hardening"]
        self.tension_only = params["tension_only"]
        self._update = None
        self._measures = None
        self._work = (dolfinx.fem.Function(self.Q), dolfinx.fem.Function(self.Q))

    def return_map(self, eps):
        """(ep, a): the plastic strain and accumulated plastic strain at axial strain eps."""
        N_tr = self.EA * (eps - self.ep_n)
        drive = N_tr if self.tension_only else abs(N_tr)
        f = drive - (self.N_y + self.H * self.a_n)
        dg = ufl.conditional(ufl.gt(f, 0.0), f, 0.0) / (self.EA + self.H)
        direction = 1.0 if self.tension_only else ufl.sign(N_tr)
        return self.ep_n + dg * direction, self.a_n + dg

    def stored_density(self, eps, GA, gamma, EI, kappa):
        """Stored energy per unit length: 1/2 (EA (eps - ep)^2 + GA gamma^2 + EI kappa^2)
        + 1/2 H a^2 (elastic plus hardening; the elastic part written as the elastic model
        writes it, so with ep = a = 0 it evaluates to the same numbers)."""
        ep, a = self.return_map(eps)
        elastic = 0.5 * (self.EA * (eps - ep) ** 2 + GA * gamma**2 + EI * kappa**2)
        return elastic + 0.5 * self.H * a ** 2

    def incremental_density(self, eps, GA, gamma, EI, kappa):
        """W per unit length: the stored energy plus the step's dissipation N_y (a - a_n),
        the potential the step minimises."""
        a = self.return_map(eps)[1]
        return self.stored_density(eps, GA, gamma, EI, kappa) + self.N_y * (a - self.a_n)

    def axial_force(self, eps):
        """N = EA (eps - ep)."""
        return self.EA * (eps - self.return_map(eps)[0])

    def bind(self, eps, dx):
        """Compile the update of the internal variables from the current state's strain, and
        the measures of the committed state over `dx`."""
        ep, a = self.return_map(eps)
        self._update = (compat.quadrature_expression(ep, self.Q, self.degree),
                        compat.quadrature_expression(a, self.Q, self.degree))
        yielded = ufl.conditional(ufl.gt(self.a_n, 0.0), 1.0, 0.0)
        self._measures = dict(zip(PLASTIC_MEASURES, (
            compat.form(self.ep_n * dx), compat.form(yielded * dx),
            compat.form(self.N_y * self.a_n * dx))))

    def commit(self):
        """ep_n, a_n <- their values at the current state (call at accepted states only)."""
        for target, expression in zip(self._work, self._update):
            compat.set_at_quadrature_points(target, expression)   # both from the old state
        self.ep_n.x.array[:] = self._work[0].x.array
        self.a_n.x.array[:] = self._work[1].x.array

    def arrays(self) -> dict:
        """The committed internal variables, for a state file."""
        return {"plastic_strain": self.ep_n.x.array.copy(),
                "accumulated_plastic_strain": self.a_n.x.array.copy()}

    def restore(self, arrays: dict):
        """Set the committed internal variables from a state file's arrays (zeros if the file
        has none: the virgin state)."""
        for name, f in (("plastic_strain", self.ep_n), ("accumulated_plastic_strain", self.a_n)):
            values = arrays.get(name)
            if values is not None and values.shape != f.x.array.shape:
                raise ValueError(f"{name}: {values.shape} values for {f.x.array.shape} points")
            f.x.array[:] = 0.0 if values is None else values

    def reset(self):
        """Back to the virgin state (no plastic strain)."""
        self.restore({})

    def measures(self) -> dict:
        """Of the committed state: the permanent elongation (integral of ep, L_f), the yielded
        length (L_f) and the dissipated energy (integral of N_y a, EA L_f)."""
        comm = self.Q.mesh.comm
        return {name: float(comm.allreduce(dolfinx.fem.assemble_scalar(form)))
                for name, form in self._measures.items()}

