"""Elastoplasticity of the fibers: axial, and in bending (plastic hinges) when asked for; linear
isotropic hardening, return mapping at the Gauss points, internal variables committed only at
accepted (converged, certified) states.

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

Bending (`bending = true`) is the same return mapping on the curvature kappa with EI, the yield
moment M_p = yield_moment EI (per unit length: yield_moment is a curvature, 1/L_f) and the
hardening H_b = hardening EI, in both senses: plastic curvature kp, accumulated b, stored
energy 1/2 EI (kappa - kp)^2 + 1/2 H_b b^2, dissipation M_p b. A Gauss point whose moment
reaches M_p with H_b = 0 is a plastic hinge.
"""
from __future__ import annotations

import dolfinx.fem
import numpy as np
import ufl

from fenics_fiber import compat

PLASTIC_MEASURES = ("plastic_elongation", "yielded_length", "dissipated_energy")
BENDING_MEASURES = ("plastic_rotation", "hinge_length")


def return_map(x, xp_n, a_n, K, Y, H, one_sided: bool):
    """(xp, a): plastic part and accumulated plastic measure of the strain x, from the committed
    xp_n, a_n, for stiffness K, yield force Y and hardening H (one_sided: yield only for a
    positive trial force)."""
    trial = K * (x - xp_n)
    drive = trial if one_sided else abs(trial)
    f = drive - (Y + H * a_n)
    dg = ufl.conditional(ufl.gt(f, 0.0), f, 0.0) / (K + H)
    direction = 1.0 if one_sided else ufl.sign(trial)
    return xp_n + dg * direction, a_n + dg


class FiberPlasticity:
    """The internal variables of one mesh and the UFL terms they enter."""

    def __init__(self, mesh, EA, EI, params, quadrature_degree: int):
        """EA, EI: the dolfinx Constants of the axial and bending stiffness; params: the
        scene's [mechanisms.plasticity] section. Its numbers enter the forms as Constants,
        so that the compiled forms serve every yield strain, moment and hardening."""
        self.Q = compat.quadrature_space(mesh, quadrature_degree)
        self.degree = quadrature_degree
        self.ep_n = dolfinx.fem.Function(self.Q, name="plastic_strain")
        self.a_n = dolfinx.fem.Function(self.Q, name="accumulated_plastic_strain")
        self.EA = EA
        # one Constant (yield strain, hardening, yield moment): no literal in the forms, and
        # one Constant only, so that UFL's operand order (which compares Constants by the
        # text of their creation counts) is the same for every model a process builds
        numbers = dolfinx.fem.Constant(mesh, np.array(
            [params.yield_strain, params.hardening, params.yield_moment], dtype=float))
        self.N_y = EA * numbers[0]
        self.H = EA * numbers[1]
        self.tension_only = params.tension_only
        self.bending = bool(params.bending)
        self.variables = [self.ep_n, self.a_n]
        if self.bending:
            self.kp_n = dolfinx.fem.Function(self.Q, name="plastic_curvature")
            self.b_n = dolfinx.fem.Function(self.Q, name="accumulated_plastic_curvature")
            self.EI = EI
            self.M_p = EI * numbers[2]
            self.H_b = EI * numbers[1]
            self.variables += [self.kp_n, self.b_n]
        self._update = None
        self._measures = None
        self._work = [dolfinx.fem.Function(self.Q) for _ in self.variables]

    def return_map(self, eps):
        """(ep, a): the plastic strain and accumulated plastic strain at axial strain eps."""
        return return_map(eps, self.ep_n, self.a_n, self.EA, self.N_y, self.H,
                          self.tension_only)

    def bending_map(self, kappa):
        """(kp, b): the plastic curvature and accumulated plastic curvature at curvature
        kappa (bending on)."""
        return return_map(kappa, self.kp_n, self.b_n, self.EI, self.M_p, self.H_b, False)

    def stored_density(self, eps, GA, gamma, EI, kappa):
        """Stored energy per unit length: 1/2 (EA (eps - ep)^2 + GA gamma^2 + EI kappa^2)
        + 1/2 H a^2 (elastic plus hardening; the elastic part written as the elastic model
        writes it, so with ep = a = 0 it evaluates to the same numbers); with bending, kappa
        - kp in place of kappa and + 1/2 H_b b^2."""
        ep, a = self.return_map(eps)
        if not self.bending:
            elastic = 0.5 * (self.EA * (eps - ep) ** 2 + GA * gamma**2 + EI * kappa**2)
            return elastic + 0.5 * self.H * a ** 2
        kp, b = self.bending_map(kappa)
        elastic = 0.5 * (self.EA * (eps - ep) ** 2 + GA * gamma**2 + EI * (kappa - kp) ** 2)
        return elastic + 0.5 * self.H * a ** 2 + 0.5 * self.H_b * b ** 2

    def incremental_density(self, eps, GA, gamma, EI, kappa):
        """W per unit length: the stored energy plus the step's dissipation N_y (a - a_n)
        (+ M_p (b - b_n) with bending), the potential the step minimises."""
        a = self.return_map(eps)[1]
        W = self.stored_density(eps, GA, gamma, EI, kappa) + self.N_y * (a - self.a_n)
        if self.bending:
            W = W + self.M_p * (self.bending_map(kappa)[1] - self.b_n)
        return W

    def axial_force(self, eps):
        """N = EA (eps - ep)."""
        return self.EA * (eps - self.return_map(eps)[0])

    def bind(self, eps, kappa, dx):
        """Compile the update of the internal variables from the current state's strains, and
        the measures of the committed state over `dx`."""
        updates = list(self.return_map(eps)) + (list(self.bending_map(kappa))
                                                if self.bending else [])
        self._update = [compat.quadrature_expression(u, self.Q, self.degree) for u in updates]
        yielded = ufl.conditional(ufl.gt(self.a_n, 0.0), 1.0, 0.0)
        dissipated = self.N_y * self.a_n * dx
        if self.bending:
            dissipated = dissipated + self.M_p * self.b_n * dx
        measures = dict(zip(PLASTIC_MEASURES, (self.ep_n * dx, yielded * dx, dissipated)))
        if self.bending:
            hinge = ufl.conditional(ufl.gt(self.b_n, 0.0), 1.0, 0.0)
            measures |= dict(zip(BENDING_MEASURES, (abs(self.kp_n) * dx, hinge * dx)))
        self._measures = {name: compat.form(f) for name, f in measures.items()}

    def commit(self):
        """The internal variables <- their values at the current state (call at accepted
        states only)."""
        for target, expression in zip(self._work, self._update):
            compat.set_at_quadrature_points(target, expression)   # all from the old state
        for variable, work in zip(self.variables, self._work):
            variable.x.array[:] = work.x.array

    def arrays(self) -> dict:
        """The committed internal variables, for a state file."""
        return {f.name: f.x.array.copy() for f in self.variables}

    def restore(self, arrays: dict):
        """Set the committed internal variables from a state file's arrays (zeros if the file
        has none: the virgin state)."""
        for f in self.variables:
            values = arrays.get(f.name)
            if values is not None and values.shape != f.x.array.shape:
                raise ValueError(f"{f.name}: {values.shape} values for {f.x.array.shape} points")
            f.x.array[:] = 0.0 if values is None else values

    def reset(self):
        """Back to the virgin state (no plastic strain)."""
        self.restore({})

    def measures(self) -> dict:
        """Of the committed state: the permanent elongation (integral of ep, L_f), the yielded
        length (L_f) and the dissipated energy (integral of N_y a + M_p b, EA L_f); with
        bending also the plastic rotation (integral of |kp|, rad) and the hinge length (where
        b > 0, L_f)."""
        comm = self.Q.mesh.comm
        return {name: float(comm.allreduce(dolfinx.fem.assemble_scalar(form)))
                for name, form in self._measures.items()}

