"""The model of a single-beam scene: a straight beam (cantilever, column) or a toggle
frame, its line mesh, the beam forms, its supports and loads. The load parameter lam runs
from 0 to 1 over the scene's load program; lengths in the scene's units."""
from __future__ import annotations

import math

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_fiber import compat
from fenics_fiber.model import beam, geometry
from fenics_fiber.solver.stability import CERTIFICATE_METHOD
from fenics_fiber.typed_scene import Scene, as_dict
from fenics_fiber.verification.elastica import column_critical_load


COMPONENTS = {"u_x": 0, "u_y": 1, "theta": 2}
SUPPORT_COMPONENTS = {"clamped": ("u_x", "u_y", "theta"), "pinned": ("u_x", "u_y"), "free": ()}


class BeamModel:
    """Mesh, forms, node dofs, supports and loads of a single-beam scene."""

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD):
        self.scene = scene
        self.layout = geometry.from_scene(scene.geometry)
        self.mesh = compat.line_mesh(comm, self.layout.points, self.layout.cells)
        self.forms = beam.build(self.mesh, scene.material, scene.model,
                                scene.mechanisms.plasticity)
        self.V = self.forms.V
        self._vertex = self._vertex_lookup()
        self.bcs, self.prescribed = self._supports()
        self.f_ref, self.load_info = self._loads()
        self.effects = self._effects()

    def _vertex_lookup(self) -> dict[str, int]:
        """Named layout node -> local mesh vertex (dolfinx reorders vertices)."""
        orig = compat.original_vertex_index(self.mesh)
        vert = compat.vertex_of_geometry_node(self.mesh)
        by_input = {int(o): int(v) for o, v in zip(orig, vert)}
        return {name: by_input[i] for name, i in self.layout.nodes.items() if i in by_input}

    def dof(self, node: str, component: str) -> int:
        """The global dof of a named layout node's component (u_x, u_y, theta)."""
        sub = self.V.sub(COMPONENTS[component])
        dofs = compat.locate_vertex_dofs(sub, np.array([self._vertex[node]]))
        return int(dofs[0])

    def value(self, node: str, component: str) -> float:
        """The current value of that dof."""
        return float(self.forms.w.x.array[self.dof(node, component)])

    def _supports(self):
        sup, geom = self.scene.supports, self.scene.geometry
        nodes = {"start": sup.start, "end": sup.start if geom.type == "toggle"
                 else sup.end}
        bcs, prescribed = [], {}
        for node, kind in nodes.items():
            for comp in SUPPORT_COMPONENTS[kind]:
                bcs.append(self._bc(node, comp, 0.0))
        for kind, node, comp in (("apex_displacement", "apex", "u_y"),
                                 ("end_rotation", "end", "theta")):
            if self.scene.load.type == kind:
                c = dolfinx.fem.Constant(self.mesh, 0.0)
                bcs.append(self._bc(node, comp, c))
                prescribed[f"{node}_{comp}"] = c
        return bcs, prescribed

    def _bc(self, node, comp, value):
        sub = self.V.sub(COMPONENTS[comp])
        dofs = compat.locate_vertex_dofs(sub, np.array([self._vertex[node]]))
        if not isinstance(value, dolfinx.fem.Constant):
            value = dolfinx.fem.Constant(self.mesh, float(value))
        return dolfinx.fem.dirichletbc(value, dofs, sub)

    def _loads(self):
        load, mat, geom = self.scene.load, self.scene.material, self.scene.geometry
        if load.type == "apex_displacement":
            return None, {"apex_deflection": load.value * geom.rise}
        if load.type == "end_rotation":
            return None, {"end_rotation": load.value}
        L = geom.length
        phi = math.radians(geom.angle)
        t = np.array([math.cos(phi), math.sin(phi)])
        n = np.array([-t[1], t[0]])
        if load.type == "tip_force":
            d = np.asarray(load.direction, float)
            force = load.alpha * mat.EI / L**2 * d / np.linalg.norm(d)
            info = {"P": float(np.linalg.norm(force))}
        else:  # compression of a clamped-free column
            P_cr = column_critical_load(L, mat.EA, mat.GA, mat.EI)
            P = load.ratio * P_cr
            force = -P * t + load.imperfection * P * n
            info = {"P": P, "P_cr": P_cr, "P_euler": math.pi**2 * mat.EI / (4 * L**2)}
        f = dolfinx.fem.petsc.create_vector(compat.form(self.forms.residual))
        f.set(0.0)
        for comp, value in zip(("u_x", "u_y"), force):
            f.setValue(self.dof("end", comp), float(value), addv=PETSc.InsertMode.ADD_VALUES)
        f.assemble()
        info["force"] = force.tolist()
        return f, info

    def set_load(self, lam: float):
        """Set the load program parameter lam (0..1): dead loads and prescribed values."""
        if "apex_u_y" in self.prescribed:
            self.prescribed["apex_u_y"].value = -lam * self.load_info["apex_deflection"]
        if "end_theta" in self.prescribed:
            self.prescribed["end_theta"].value = lam * self.load_info["end_rotation"]

    def observables(self) -> dict:
        """The scene observables of the current state (tip or apex; plastic measures)."""
        g = self.scene.geometry
        out = {}
        if self.forms.plasticity is not None:
            out["plasticity"] = self.forms.plasticity.measures()
        if g.type == "straight":
            L = g.length
            return out | {"tip": {"u_x": self.value("end", "u_x") / L,
                                  "u_y": self.value("end", "u_y") / L,
                                  "theta": self.value("end", "theta")}}
        return out | {"apex": {"deflection": -self.value("apex", "u_y") / g.rise}}

    def _effects(self) -> dict:
        s = self.scene
        return {
            "geometry": f"{s.geometry.type} beam, {s.geometry.elements} elements "
                        "per member",
            "kinematics": s.model.kinematics,
            "forms": ["beam_residual", "beam_jacobian", "strain_energy", "internal_force"]
                     + (["axial_force_output"] if s.output.xdmf else []),
            "supports": as_dict(s.supports),
            "loads": {"apex_displacement": ["prescribed apex displacement"],
                      "end_rotation": ["prescribed end rotation"]}.get(
                          s.load.type, ["dead tip force"]),
            "stability": CERTIFICATE_METHOD if s.solver.stability
                         else "off",
            "stabilisation": s.solver.stabilisation + " (linear-algebra term, only "
                             "where plain Newton fails)",
            "inclusion": None,
            "network": None,
            "metrics": [],
            "mechanisms": ["plasticity"] if s.mechanisms.plasticity.enabled else [],
            "program": "load to the target and back to zero" if s.load.unload
                       else "load to the target",
        }
