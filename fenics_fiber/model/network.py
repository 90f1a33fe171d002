"""The network model of a scene: the cut network, its fiber mesh, the beam forms, the
inclusions' Dirichlet data (rigid) or condensed ports (compliant), the clamped boundary, the
mechanisms' energy terms (links, joints, plasticity) and the loads.

Rigid-inclusion limit: the attachment nodes follow u = -eps_r (X - c), theta = 0 (engineering
radial strain eps_r); the load parameter of the continuation is eps_r itself. Dofs come in
blocks (u_x, u_y, theta) per node of the P2 fiber mesh; lengths in L_f.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI

from fenics_fiber import compat
from fenics_fiber.analysis.metrics import segment_radius
from fenics_fiber.io.files import content_hash, save_arrays
from fenics_fiber.model import beam
from fenics_fiber.model.crosslinks import CrossLinks
from fenics_fiber.model.joints import JointWelds
from fenics_fiber.model.link_events import LinkEvents
from fenics_fiber.network.cut import scene_network
from fenics_fiber.network.graph import NetworkError, nearest_circle
from fenics_fiber.network.mesh import ATTACHMENT_TAG, mesh_network
from fenics_fiber.scene import inclusion_models
from fenics_fiber.typed_scene import Scene, as_dict


class NetworkModel:
    """Network, fiber mesh, beam forms and the rigid-inclusion Dirichlet data of a scene."""

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD, warn=None):
        p, inc = scene.network, scene.inclusion
        self.scene = scene
        t0 = time.perf_counter()
        self.net = scene_network(scene, warn)
        self.timing = {"generate": time.perf_counter() - t0}
        t0 = time.perf_counter()
        self.split = self._rupturing_joints(scene)
        meshes = mesh_network(self.net, p.elements_per_segment, comm, inclusion=False,
                              order=1, split=self.split)
        self.timing["mesh"] = time.perf_counter() - t0
        self.mesh = meshes.fibers
        self.forms = beam.build(self.mesh, scene.material, scene.model,
                                scene.mechanisms.plasticity)
        self.plasticity = self.forms.plasticity
        V = self.forms.V
        self.c = np.asarray(self.net.center)
        self.centers = self.net.inclusion_centers()
        self.radii = self.net.inclusion_radii()
        vt = meshes.fiber_vertices
        attached = vt.indices[vt.values == ATTACHMENT_TAG]
        self.attached_blocks = compat.locate_vertex_dofs(V, attached)
        X = V.tabulate_dof_coordinates()[:, :2]
        at = X[self.attached_blocks]
        self.attached_owner = nearest_circle(at, self.centers, self.radii)
        self.attached_offsets = at - self.centers[self.attached_owner]
        self.ratios = np.array(inc.strain_ratios or [1.0] * len(self.centers))
        self.programs = self._level_programs(inc.levels, scene.load.levels)
        self.drive(range(len(self.centers)))
        self.g = dolfinx.fem.Function(V)
        self.models = inclusion_models(as_dict(inc))
        rigid = np.array([m == "rigid" for m, _ in self.models])[self.attached_owner]
        self.bcs = [dolfinx.fem.dirichletbc(self.g, self.attached_blocks[rigid])] \
            if rigid.any() else []
        self.clamped_blocks = np.zeros(0, dtype=np.int32)
        if p.boundary == "clamped":
            vx = compat.vertex_coordinates_by_vertex(self.mesh)
            edge = np.flatnonzero(np.abs(vx).max(axis=1) > 0.5 * self.net.domain_size - 0.5)
            self.clamped_blocks = compat.locate_vertex_dofs(V, edge)
            self.bcs.append(dolfinx.fem.dirichletbc(dolfinx.fem.Function(V),
                                                    self.clamped_blocks))
        self._fibers(meshes.fiber_cells, X)
        t0 = time.perf_counter()
        owner = self.net.attachment_owner()
        self.ports = [self._compliant(k, ratio, inc, comm, self.net.attachment[owner == k])
                      for k, (model, ratio) in enumerate(self.models) if model == "compliant"
                      and (owner == k).any()]
        if self.ports:
            self.timing["inclusion"] = time.perf_counter() - t0
        self.terms = list(self.ports)
        self.links = self.events = self.joints = None
        if scene.mechanisms.formation.enabled or self.split:
            self._link_mechanisms()

    def _link_mechanisms(self):
        """Cross-links (an energy term) and their formation and rupture (the event hook)."""
        s, EI = self.scene, self.scene.material.EI
        formation = s.mechanisms.formation
        k = formation.link_stiffness
        constrained = np.unique(np.concatenate([bc.dof_indices()[0] for bc in self.bcs])) \
            if self.bcs else np.zeros(0, dtype=np.int32)
        self.links = CrossLinks(self.X, self.cell_blocks, k * s.material.EA, k * EI,
                                constrained)
        if self.split:
            self.joints = self._joint_welds(k * s.material.EA, k * EI, constrained)
            self.terms.append(self.joints)
        self.events = LinkEvents(self.links, self.cell_segment, self.net.nodes,
                                 self.net.segments, EI, formation, s.mechanisms.rupture,
                                 self.joints)
        self.terms.append(self.links)

    def _rupturing_joints(self, scene) -> frozenset:
        """The nodes split into one vertex per segment end (rupture applies_to = 'all'):
        every node of two or more segments but the attachment nodes and, with a clamped
        boundary, the clamped ones."""
        rupture = scene.mechanisms.rupture
        if not (rupture.enabled and rupture.applies_to == "all"):
            return frozenset()
        net = self.net
        joint = net.degrees() >= 2
        joint[net.attachment] = False
        if scene.network.boundary == "clamped":
            joint &= np.abs(net.nodes).max(axis=1) <= 0.5 * net.domain_size - 0.5
        return frozenset(np.flatnonzero(joint).tolist())

    def _joint_welds(self, k_u: float, k_t: float, constrained) -> JointWelds:
        """The welds of the split joints (model/joints.py), one end per segment end there."""
        seg, end = np.nonzero(np.isin(self.net.segments, list(self.split)))
        supported = np.concatenate([self.attached_blocks, self.clamped_blocks])
        return JointWelds(self.net.segments[seg, end], seg, self.seg_blocks[seg, end],
                          self.far_blocks[seg, end], k_u, k_t, constrained,
                          (self.cell_blocks, self.cell_segment, self.seg_blocks, supported))

    def _compliant(self, k: int, ratio: float, inc, comm, own: np.ndarray):
        """The port energy of compliant inclusion k (fenics_fiber.model.inclusion): its elastic
        disk condensed at its attachment nodes `own`, contracting with its own strain."""
        from fenics_fiber.model.inclusion import PortEnergy, port_stiffness
        c = self.centers[k]
        disk = dataclasses.replace(self.net, center=tuple(c), radius=float(self.radii[k]),
                                   attachment=own, centers=None, radii=None)
        S = port_stiffness(disk, ratio, self.scene.material.EA, inc.poisson, comm,
                           inc.mesh_size or None)
        blocks = self.node_block[own]
        dofs = (3 * blocks[:, None] + np.arange(3)).ravel().astype(np.int32)
        rel = self.net.nodes[own] - c

        def target(eps):
            q = np.zeros((len(blocks), 3))
            q[:, :2] = -self.inclusion_strains(eps)[k] * rel
            return q.ravel()
        return PortEnergy(dofs, S, target)

    def attachment_forces(self, cont) -> np.ndarray:
        """(attachment dof blocks, 2): the internal force of the fibers and cross-links at
        each attachment node at the current state of `cont` (the reactions, EA units)."""
        fint = cont.internal_force()
        total = fint.array.copy()
        fint.destroy()
        if self.links is not None and len(self.links):
            dofs, grad = self.links.gradient(cont.x.array_r)
            np.add.at(total, dofs.ravel(), grad.ravel())
        return total.reshape(-1, 3)[self.attached_blocks, :2]

    def net_forces(self, cont) -> list:
        """The net force [F_x, F_y] the matrix exerts on each inclusion (EA units): minus the
        sum of the reactions at its attachment nodes."""
        f = self.attachment_forces(cont)
        return [(-f[self.attached_owner == k].sum(axis=0)).tolist()
                for k in range(len(self.centers))]

    def _fibers(self, cell_tags, X):
        """Per-segment data: end-node dof blocks, reference midpoint radius, cell -> segment."""
        mesh, V = self.mesh, self.forms.V
        self.cell_blocks = compat.cell_dofs(V)       # vertex dofs first (basix ordering)
        order = np.argsort(cell_tags.indices)
        self.cell_segment = cell_tags.values[order] - 1
        self.seg_blocks, self.far_blocks = self._end_blocks(X)          # (m, 2) each
        self.node_block = np.full(len(self.net.nodes), -1, dtype=np.int64)
        self.node_block[self.net.segments] = self.seg_blocks     # a split joint: one of them
        mid = self.net.nodes[self.net.segments].mean(axis=1)
        self.seg_r = np.min([segment_radius(mid, c, R)     # r_f, Lagrangian, to the nearest
                             for c, R in zip(self.centers, self.radii)], axis=0)  # inclusion
        V0 = compat.function_space(mesh, "DG", 0)
        self._cell_dof = compat.dg0_cell_dofs(V0)
        # contour length and axial force with the beam's own quadrature (its strains are
        # exact at the Gauss points only)
        v0 = ufl.TestFunction(V0)
        self._contour_form = compat.form(beam.contour_density(self.forms.w, mesh) * v0
                                         * self.forms.dx)
        self._force_form = compat.form(self.forms.axial_force * v0 * self.forms.dx)
        self._energy_form = compat.form(self.forms.energy_density * v0 * self.forms.dx)
        self.seg_length = self.net.lengths()
        self.X = X

    def _end_blocks(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(segments, 2) the dof blocks of each segment's end nodes: the vertex of one of its
        cells at the end (at a split joint each segment has its own); and (segments, 2) the
        other vertex of that end cell."""
        ends, seg = self.cell_blocks[:, :2], self.cell_segment
        out = np.full((len(self.net.segments), 2), -1, dtype=np.int64)
        far = out.copy()
        tol = 1e-9 * max(1.0, self.net.domain_size)
        for e in (0, 1):
            at = self.net.nodes[self.net.segments[seg, e]]
            for v in (0, 1):
                hit = np.hypot(*(X[ends[:, v]] - at).T) < tol
                out[seg[hit], e] = ends[hit, v]
                far[seg[hit], e] = ends[hit, 1 - v]
        if (out < 0).any():
            bad = int(np.flatnonzero((out < 0).any(axis=1))[0])
            raise NetworkError("network", f"segment {bad} has no mesh cell at an end node: "
                               "segments that overlap along one line (the lab generator's "
                               "fixed edge nodes with network.crop near 0) or ends the mesher "
                               "merged")
        return out, far

    def drive(self, moving, held=None):
        """Which inclusions follow the load parameter (indices into self.centers); the others
        hold the load parameter `held` (one per inclusion; default 0)."""
        n = len(self.centers)
        self.moving = np.isin(np.arange(n), list(moving))
        self.held = np.zeros(n) if held is None else np.asarray(held, float)

    @staticmethod
    def _level_programs(programs: list, levels: list):
        """inclusion.levels as interpolation tables (load parameter, strain of each
        inclusion), from 0 through the sorted load.levels; None when not given."""
        if not programs:
            return None
        order = np.argsort(levels)
        return (np.concatenate([[0.0], np.asarray(levels, float)[order]]),
                np.array([np.concatenate([[0.0], np.asarray(p, float)[order]])
                          for p in programs]))

    def inclusion_strains(self, eps: float) -> np.ndarray:
        """The strain of every inclusion at load parameter eps, applied to eps (moving) or
        to its held value: its strain ratio times it, or its own level program
        (inclusion.levels) interpolated at it."""
        x = np.where(self.moving, eps, self.held)
        if self.programs is None:
            return self.ratios * x
        xp, fp = self.programs
        return np.array([np.interp(xi, xp, f) for xi, f in zip(x, fp)])

    def set_load(self, eps: float):
        """Prescribe each rigid inclusion's displacement u = -eps_i (X - c_i), theta = 0 at
        its attachment dofs (eps_i: inclusion_strains(eps))."""
        a = self.g.x.array
        b = self.attached_blocks
        e = self.inclusion_strains(eps)[self.attached_owner]
        a[3 * b] = -e * self.attached_offsets[:, 0]
        a[3 * b + 1] = -e * self.attached_offsets[:, 1]
        a[3 * b + 2] = 0.0

    def load_tags(self, eps: float, cont) -> dict:
        """What a state of `cont` at load eps records of the inclusions: with several, each
        one's strain (`inclusion_strains`) and the net force on it (`inclusion_forces`);
        nothing with one."""
        return ({"inclusion_strains": self.inclusion_strains(eps).tolist(),
                 "inclusion_forces": self.net_forces(cont)} if len(self.centers) > 1 else {})

    def _per_segment(self, form) -> np.ndarray:
        """Sum over each segment's cells of a DG0-tested cell integral."""
        vec = dolfinx.fem.petsc.assemble_vector(form)
        per_cell = vec.array[self._cell_dof]
        vec.destroy()
        return np.bincount(self.cell_segment, weights=per_cell, minlength=len(self.net.segments))

    def axial_forces(self) -> np.ndarray:
        """Length-averaged axial force EA eps of each segment (reference length)."""
        return self._per_segment(self._force_form) / self.seg_length

    def excess_lengths(self) -> np.ndarray:
        """xi_f = deformed contour length - deformed chord, per segment (L_f)."""
        contour = self._per_segment(self._contour_form)
        u = self.forms.w.x.array.reshape(-1, 3)[:, :2]
        ends = self.X[self.seg_blocks] + u[self.seg_blocks]                # (m, 2, 2)
        chord = np.hypot(*(ends[:, 1] - ends[:, 0]).T)
        return contour - chord

    def fiber_state(self) -> dict:
        """What the metrics need of the current state (fenics_fiber.metrics.FiberState):
        the dof vector w (blocks of u_x, u_y, theta) and per segment xi_f, the length-averaged
        axial force N_f and the strain energy W_f."""
        state = {"w": self.forms.w.x.array.copy(), "xi": self.excess_lengths(),
                 "N": self.axial_forces(), "energy": self._per_segment(self._energy_form)}
        return state | self.internal_arrays()

    def internal_arrays(self) -> dict:
        """The mechanisms' state: committed plastic strains and the formed links."""
        arrays = self.plasticity.arrays() if self.plasticity is not None else {}
        return arrays | (self.links.arrays() if self.links is not None else {}) \
            | (self.joints.arrays() if self.joints is not None else {})

    def start_from(self, arrays: dict) -> np.ndarray:
        """Set the internal variables of a state file's arrays (none: the virgin matrix);
        returns its w."""
        if self.plasticity is not None:
            self.plasticity.restore(arrays)
        if self.links is not None:
            self.links.restore(arrays, len(self.cell_segment))
        if self.joints is not None:
            self.joints.restore(arrays)
        return arrays["w"]

    def state_hash(self, arrays: dict) -> str:
        """Content hash of a start state: its w, and its internal variables if any (absent
        arrays: the virgin matrix's)."""
        virgin = self.internal_arrays_of_virgin()
        if not virgin:
            return content_hash(arrays["w"])
        internal = [np.asarray(arrays.get(k, v), float).ravel() for k, v in virgin.items()]
        return content_hash(np.concatenate([arrays["w"], *internal]))

    def internal_arrays_of_virgin(self) -> dict:
        """The mechanisms' arrays of the virgin matrix (zeros, no links)."""
        virgin = {}
        if self.plasticity is not None:
            n = self.plasticity.ep_n.x.array.shape
            virgin |= {k: np.zeros(n) for k in self.plasticity.arrays()}
        if self.links is not None:
            virgin |= CrossLinks(self.X, self.cell_blocks, 1.0, 1.0, []).arrays()
        if self.joints is not None:
            virgin |= {"joint_end_active": np.ones(len(self.joints.node), dtype=np.int8),
                       "joint_held_dofs": np.zeros(0, dtype=np.int64),
                       "joint_held_values": np.zeros(0)}
        return virgin

    def save_fibers(self, path: Path) -> str:
        """The reference data the metrics need (fenics_fiber.metrics.FiberGeometry); returns
        the file's SHA-256."""
        return save_arrays(path, X=self.X, cell_blocks=self.cell_blocks,
                    cell_segment=self.cell_segment, seg_blocks=self.seg_blocks,
                    seg_length=self.seg_length, center=self.c,
                    radius=np.float64(self.net.radius),
                    domain_size=np.float64(self.net.domain_size),
                    fiber_length=np.float64(1.0),
                    **({"centers": self.centers, "radii": self.radii}
                       if len(self.centers) > 1 else {}))

    def cell_excess_lengths(self) -> np.ndarray:
        """Each cell carries its segment's excess length (XDMF cell data)."""
        return self.excess_lengths()[self.cell_segment]
