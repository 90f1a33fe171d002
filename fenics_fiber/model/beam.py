"""Planar Reissner (Timoshenko) beam on a 1D mesh in 2D: UFL kinematics and energies.

Unknowns w = (u_x, u_y, theta), Lagrange of one degree for all three, on straight cells.
With t0 the unit cell tangent (orientation-free), n0 = perp(t0), d/ds = grad(.) t0,
a = t0 + du/ds and R(theta) the rotation:
  nonlinear (geometrically exact): eps = a.R t0 - 1, gamma = a.R n0,       kappa = theta'
  linearised:                      eps = u'.t0,      gamma = u'.n0 - theta, kappa = theta'
Strain energy density 1/2 (EA eps^2 + GA gamma^2 + EI kappa^2) per unit reference length
(the axial part, and the bending part if asked for, elastoplastic with
[mechanisms.plasticity], model/plasticity.py).
All cell terms use ONE quadrature degree (2 = 2-point Gauss, free of shear/membrane locking
with P2; mixing degrees triggers an FFCx 0.5 code-generation bug).
"""
from __future__ import annotations

from dataclasses import dataclass

import dolfinx.fem
import ufl

from fenics_fiber import compat
from fenics_fiber.model.plasticity import FiberPlasticity


@dataclass
class BeamForms:
    """The UFL forms and expressions of one beam model on one mesh."""
    V: object                 # function space of w
    w: object                 # current state
    residual: object          # UFL: internal virtual work dPi(w; v)
    jacobian: object          # UFL
    strain_energy: object     # UFL scalar form
    energy_density: object    # UFL expression: strain energy per unit reference length
    axial_force: object       # UFL expression EA*eps
    strains: tuple            # (eps, gamma, kappa) UFL expressions
    dx: object
    plasticity: FiberPlasticity | None = None   # internal variables, when enabled


def tangent(mesh):
    """Unit tangent t0 of each straight cell (orientation of the cell)."""
    J = ufl.Jacobian(mesh)
    t = ufl.as_vector([J[0, 0], J[1, 0]])
    return t / ufl.sqrt(ufl.dot(t, t))


def contour_density(w, mesh):
    """|t0 + du/ds|: deformed length per unit reference length (its integral is the contour)."""
    t0 = tangent(mesh)
    a = t0 + ufl.dot(ufl.grad(ufl.as_vector([w[0], w[1]])), t0)
    return ufl.sqrt(ufl.dot(a, a))


def strains(w, mesh, kinematics: str):
    """(eps, gamma, kappa) of state w: geometrically exact or linearised (docs/model.md section
    2)."""
    t0 = tangent(mesh)
    n0 = ufl.as_vector([-t0[1], t0[0]])
    u = ufl.as_vector([w[0], w[1]])
    theta = w[2]
    du = ufl.dot(ufl.grad(u), t0)
    kappa = ufl.dot(ufl.grad(theta), t0)
    if kinematics == "linear":
        return ufl.dot(du, t0), ufl.dot(du, n0) - theta, kappa
    c, s = ufl.cos(theta), ufl.sin(theta)
    Rt0 = ufl.as_vector([c * t0[0] - s * t0[1], s * t0[0] + c * t0[1]])
    Rn0 = ufl.as_vector([c * n0[0] - s * n0[1], s * n0[0] + c * n0[1]])
    a = t0 + du
    return ufl.dot(a, Rt0) - 1.0, ufl.dot(a, Rn0), kappa


def build(mesh, material, model, plasticity=None) -> BeamForms:
    """The beam forms of a mesh for the scene's [material] and [model] tables, and, when
    `plasticity` (the [mechanisms.plasticity] table) is enabled, axial elastoplasticity: the
    residual is then the derivative of the step's incremental potential (model/plasticity.py)
    and the strain energy the stored energy."""
    V = compat.function_space(mesh, "Lagrange", model.degree, (3,))
    w = dolfinx.fem.Function(V, name="w")
    degree = model.quadrature_degree
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": degree})
    EA, GA, EI = (dolfinx.fem.Constant(mesh, float(v))
                  for v in (material.EA, material.GA, material.EI))
    eps, gamma, kappa = strains(w, mesh, model.kinematics)
    plastic = None
    if plasticity is not None and plasticity.enabled:
        plastic = FiberPlasticity(mesh, EA, EI, plasticity, degree)
        plastic.bind(eps, kappa, dx)
        density = plastic.stored_density(eps, GA, gamma, EI, kappa)
        potential = plastic.incremental_density(eps, GA, gamma, EI, kappa) * dx
        axial_force = plastic.axial_force(eps)
    else:      # the elastic forms exactly as before mechanisms existed (bitwise results)
        density = 0.5 * (EA * eps**2 + GA * gamma**2 + EI * kappa**2)
        potential = density * dx
        axial_force = EA * eps
    v = ufl.TestFunction(V)
    residual = ufl.derivative(potential, w, v)
    jacobian = ufl.derivative(residual, w, ufl.TrialFunction(V))
    return BeamForms(V, w, residual, jacobian, density * dx, density, axial_force,
                     (eps, gamma, kappa), dx, plastic)
