"""The paper's experiment on one network: contraction of the inclusion and recovery from each level.

Rigid-inclusion limit: the attachment nodes follow u = -eps_r (X - c), theta = 0 (engineering
radial strain eps_r); the outer boundary is free. The load parameter of the continuation is
eps_r itself. One contraction path runs through all levels, through load marks every
`load.record_every` and at every level; every recovery starts from the contraction's saved
state at its level and runs back to eps_r = 0. A branch that cannot pass a load stops with
its error and keeps its converged states; the other branches still run. Rerunning into the
same DIR reuses, resumes or extends what is there and verified (fenics_fiber.branch_store).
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
from fenics_fiber.analysis.metrics import REGIONS, force_threshold, segment_radius, tension_fraction
from fenics_fiber.experiment.branch_store import MARK_TOL, BranchStore, content_hash
from fenics_fiber.experiment.probe import probe
from fenics_fiber.experiment.programs import (
    cycles,
    marks,
    ordered_inclusions,
    program_tags,
    train_sweep,
)
from fenics_fiber.experiment.records import BranchRecord
from fenics_fiber.io.files import save_arrays
from fenics_fiber.io.xdmf import BeamXDMF
from fenics_fiber.model import beam
from fenics_fiber.model.crosslinks import CrossLinks
from fenics_fiber.model.joints import JOINT_MEASURES, JointWelds
from fenics_fiber.model.link_events import LINK_MEASURES, LinkEvents
from fenics_fiber.model.plasticity import BENDING_MEASURES, PLASTIC_MEASURES
from fenics_fiber.network.cut import network_label, scene_network
from fenics_fiber.network.files import save_network
from fenics_fiber.network.graph import NetworkError, nearest_circle
from fenics_fiber.network.mesh import ATTACHMENT_TAG, mesh_network
from fenics_fiber.network.statistics import statistics as network_statistics
from fenics_fiber.scene import LEVEL_DECIMALS, inclusion_models, run_identity
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.solver.records import ContinuationError, State, Stats
from fenics_fiber.solver.stability import CERTIFICATE_METHOD

REGION = REGIONS[0]     # L_f: the region of excess_length_2Lf and the force fractions


class NetworkModel:
    """Network, fiber mesh, beam forms and the rigid-inclusion Dirichlet data of a scene."""

    def __init__(self, scene: dict, comm=MPI.COMM_WORLD, warn=None):
        p, inc = scene["network"], scene["inclusion"]
        self.scene = scene
        t0 = time.perf_counter()
        self.net = scene_network(scene, warn)
        self.timing = {"generate": time.perf_counter() - t0}
        t0 = time.perf_counter()
        self.split = self._rupturing_joints(scene)
        meshes = mesh_network(self.net, p["elements_per_segment"], comm, inclusion=False,
                              order=1, split=self.split)
        self.timing["mesh"] = time.perf_counter() - t0
        self.mesh = meshes.fibers
        self.forms = beam.build(self.mesh, scene["material"], scene["model"],
                                scene["mechanisms.plasticity"])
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
        self.ratios = np.array(inc["strain_ratios"] or [1.0] * len(self.centers))
        self.programs = self._level_programs(inc["levels"], scene["load"]["levels"])
        self.drive(range(len(self.centers)))
        self.g = dolfinx.fem.Function(V)
        self.models = inclusion_models(inc)
        rigid = np.array([m == "rigid" for m, _ in self.models])[self.attached_owner]
        self.bcs = [dolfinx.fem.dirichletbc(self.g, self.attached_blocks[rigid])] \
            if rigid.any() else []
        self.clamped_blocks = np.zeros(0, dtype=np.int32)
        if p["boundary"] == "clamped":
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
        if scene["mechanisms.formation"]["enabled"] or self.split:
            self._link_mechanisms()

    def _link_mechanisms(self):
        """Cross-links (an energy term) and their formation and rupture (the event hook)."""
        s, EI = self.scene, self.scene["material"]["EI"]
        formation = s["mechanisms.formation"]
        k = formation["link_stiffness"]
        constrained = np.unique(np.concatenate([bc.dof_indices()[0] for bc in self.bcs])) \
            if self.bcs else np.zeros(0, dtype=np.int32)
        self.links = CrossLinks(self.X, self.cell_blocks, k * s["material"]["EA"], k * EI,
                                constrained)
        if self.split:
            self.joints = self._joint_welds(k * s["material"]["EA"], k * EI, constrained)
            self.terms.append(self.joints)
        self.events = LinkEvents(self.links, self.cell_segment, self.net.nodes,
                                 self.net.segments, EI, formation, s["mechanisms.rupture"],
                                 self.joints)
        self.terms.append(self.links)

    def _rupturing_joints(self, scene) -> frozenset:
        """The nodes split into one vertex per segment end (rupture applies_to = 'all'):
        every node of two or more segments but the attachment nodes and, with a clamped
        boundary, the clamped ones."""
        rupture = scene["mechanisms.rupture"]
        if not (rupture["enabled"] and rupture["applies_to"] == "all"):
            return frozenset()
        net = self.net
        joint = net.degrees() >= 2
        joint[net.attachment] = False
        if scene["network"]["boundary"] == "clamped":
            joint &= np.abs(net.nodes).max(axis=1) <= 0.5 * net.domain_size - 0.5
        return frozenset(np.flatnonzero(joint).tolist())

    def _joint_welds(self, k_u: float, k_t: float, constrained) -> JointWelds:
        """The welds of the split joints (model/joints.py), one end per segment end there."""
        seg, end = np.nonzero(np.isin(self.net.segments, list(self.split)))
        supported = np.concatenate([self.attached_blocks, self.clamped_blocks])
        return JointWelds(self.net.segments[seg, end], seg, self.seg_blocks[seg, end],
                          self.far_blocks[seg, end], k_u, k_t, constrained,
                          (self.cell_blocks, self.cell_segment, self.seg_blocks, supported))

    def _compliant(self, k: int, ratio: float, inc: dict, comm, own: np.ndarray):
        """The port energy of compliant inclusion k (fenics_fiber.model.inclusion): its elastic
        disk condensed at its attachment nodes `own`, contracting with its own strain."""
        from fenics_fiber.model.inclusion import PortEnergy, port_stiffness
        c = self.centers[k]
        disk = dataclasses.replace(self.net, center=tuple(c), radius=float(self.radii[k]),
                                   attachment=own, centers=None, radii=None)
        S = port_stiffness(disk, ratio, self.scene["material"]["EA"], inc["poisson"], comm,
                           inc["mesh_size"] or None)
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

    def observables(self, fibers: dict | None = None) -> dict:
        """Scene observables of the current state; `fibers` = its fiber_state(), if at hand."""
        fibers = fibers or self.fiber_state()
        u = fibers["w"].reshape(-1, 3)[:, :2]
        xi, N = fibers["xi"], fibers["N"]
        region = (self.seg_r >= 0) & (self.seg_r < REGION)
        settings = self.scene["metrics"]
        threshold = force_threshold(N, settings["tension_threshold"], settings["force_floor"])
        return {"max_displacement": float(np.hypot(*u.T).max()),
                "excess_length_2Lf": float(xi[region].sum()),
                "tension_fraction_2Lf": tension_fraction(N, self.seg_length, region, threshold),
                "compression_fraction_2Lf": tension_fraction(-N, self.seg_length, region,
                                                             threshold),
                "force_threshold": float(threshold),
                **(self.plasticity.measures() if self.plasticity is not None else {}),
                **(self.events.measures() if self.events is not None else {})}

    def effects(self) -> dict:
        """The results document's `effects`: what was built for this scene."""
        s = self.scene
        return {"geometry": f"{network_label(s)}, "
                            f"{len(self.net.segments)} segments x "
                            f"{s['network']['elements_per_segment']} elements",
                "kinematics": s["model"]["kinematics"],
                "forms": ["beam_residual", "beam_jacobian", "strain_energy", "internal_force",
                          "contour_length"]
                         + (["axial_force_output"] if s["output"]["xdmf"] else []),
                "supports": f"{s['network']['boundary']} outer boundary",
                "loads": self._load_text(),
                "stability": CERTIFICATE_METHOD if s["solver"]["stability"]
                             else "off",
                "stabilisation": s["solver"]["stabilisation"],
                "inclusion": self._inclusion_text(),
                "network": network_statistics(self.net),
                "metrics": ["max_displacement", "excess_length_2Lf", "tension_fraction_2Lf",
                            "compression_fraction_2Lf"]
                           + list(PLASTIC_MEASURES if self.plasticity else ())
                           + list(BENDING_MEASURES if self.plasticity is not None
                                  and self.plasticity.bending else ())
                           + list(LINK_MEASURES if self.links is not None else ())
                           + list(JOINT_MEASURES if self.joints is not None else ()),
                "mechanisms": self.mechanisms()}

    def _load_text(self) -> list[str]:
        """effects.loads: how the inclusions are driven."""
        rigid = [m == "rigid" for m, _ in self.models]
        out = []
        if any(rigid):
            nodes = int(np.isin(self.attached_owner, np.flatnonzero(rigid)).sum())
            out.append(f"rigid inclusion{'s' if sum(rigid) > 1 else ''}: prescribed radial "
                       f"contraction at {nodes} attachment nodes")
        if not all(rigid):
            out.append(f"thermal contraction of the elastic inclusion"
                       f"{'s' if len(rigid) - sum(rigid) > 1 else ''}")
        return out

    def _inclusion_text(self) -> str:
        """effects.inclusion: the model of each inclusion, and what it was built of."""
        ports = iter(self.ports)
        texts = [f"compliant (stiffness ratio {ratio:g}, condensed at "
                 f"{len(next(ports).dofs) // 3} ports)"
                 if model == "compliant" and (self.attached_owner == k).any() else
                 "compliant (no ports)" if model == "compliant" else "rigid"
                 for k, (model, ratio) in enumerate(self.models)]
        if len(self.centers) == 1:
            return texts[0]
        if len(set(texts)) == 1 and texts[0] == "rigid":
            return (f"{len(self.centers)} rigid inclusions at {self.centers.tolist()}, "
                    f"diameters {(2 * self.radii).tolist()}")
        return "; ".join(f"inclusion {k + 1} at {c}, diameter {2 * r:g}: {t}" for k, (c, r, t)
                         in enumerate(zip(self.centers.tolist(), self.radii, texts)))

    def mechanisms(self) -> list[str]:
        """The mechanisms built for this scene."""
        s = self.scene
        return [name for name, on in (("plasticity", self.plasticity is not None),
                                      ("formation", s["mechanisms.formation"]["enabled"]),
                                      ("rupture", s["mechanisms.rupture"]["enabled"])) if on]


def perturbation_test(cont: Continuation, size: float = 1e-4, seed: int = 0) -> float:
    """Max |w - w_0| after a random perturbation of size `size` (L_f, rad) and an undamped
    re-solve at the same load: ~0 when the state is an isolated stable equilibrium."""
    x0 = cont.x.array.copy()
    rng = np.random.default_rng(seed)
    cont.x.array[:] = x0 + size * rng.uniform(-1, 1, size=x0.shape)
    ok, _ = cont.solve_at(cont.lam)
    moved = float(np.abs(cont.x.array - x0).max()) if ok else float("nan")
    cont.x.array[:] = x0
    cont.set_load(cont.lam)
    return moved


class StateRecorder:
    """The on_accept callback of a network run: each accepted state gets its phase, level,
    flag and observables, its fiber state saved (DIR/states/BRANCH/<index>.npz), an XDMF step
    and a progress line."""

    def __init__(self, model: NetworkModel, store: BranchStore, step_progress):
        self.model, self.store, self.step_progress = model, store, step_progress
        self.name, self.phase, self.level, self.xdmf, self.index = None, None, None, None, 0
        self.tags = {}
        self.cont = None        # the Continuation it records for (set once that exists)

    def start(self, name: str, phase: str, level: float | None, first_index: int = 0,
              xdmf: BeamXDMF | None = None, tags: dict | None = None):
        """Begin recording branch `name` (its states numbered from first_index; `tags`, the
        `cycle` and `stage` of a load program's branch, are set on its states)."""
        self.name, self.phase, self.level, self.tags = name, phase, level, tags or {}
        self.index, self.xdmf = first_index, xdmf

    def __call__(self, state):
        state.extra.update({"phase": self.phase, "eps_r": state.load, "level": self.level,
                            "flagged": not state.stable if state.stable is not None
                            else not state.certified})
        state.extra.update(self.tags | self.model.load_tags(state.load, self.cont))
        fibers = self.model.fiber_state()
        state.extra.update(self.model.observables(fibers))
        state.extra.update(self.store.save_state(self.name, self.index, fibers))
        self.index += 1
        if self.xdmf is not None:
            self.xdmf.write(state.load)
        self.step_progress(f"    {self.phase} (level {self.level}) eps_r = {state.load:.4f}: "
                           f"{state.iterations} Newton iterations, "
                           f"{'FLAGGED' if state.extra['flagged'] else 'certified'}")


class NetworkProgram:
    """Contraction through all levels, then recovery from each, into one run directory."""

    def __init__(self, scene: dict, out: Path, comm=MPI.COMM_WORLD, progress=print,
                 step_progress=None):
        self.scene, self.out, self.progress = scene, Path(out), progress
        self.t_start = time.perf_counter()
        self.levels = sorted(scene["load"]["levels"])
        # a bad network fails before DIR is claimed
        self.model = NetworkModel(scene, comm, warn=progress)
        self.store = BranchStore(self.out, run_identity(scene), scene, progress)
        self.store.claim()
        save_network(self.model.net, self.out / "network.geom.json", scene["network"])
        if scene["output"]["xdmf"]:
            (self.out / "xdmf").mkdir(exist_ok=True)
        self.files = {"fibers.npz": self.model.save_fibers(self.out / "fibers.npz")}
        self.recorder = StateRecorder(self.model, self.store,
                                      step_progress or (lambda line: None))
        t0 = time.perf_counter()
        self.cont = Continuation(self.model.forms, self.model.bcs, self.model.set_load, None,
                                 scene["solver"], comm, on_accept=self.recorder,
                                 terms=self.model.terms, event_hook=self.model.events)
        self.recorder.cont = self.cont
        self.timing = dict(self.model.timing, compile=time.perf_counter() - t0)

    def _xdmf(self, name: str, kept: list) -> BeamXDMF | None:
        """The branch's XDMF, with the kept states of a resumed branch written first."""
        if not self.scene["output"]["xdmf"]:
            return None
        model = self.model
        xdmf = BeamXDMF(self.out / "xdmf" / f"{name}.xdmf", model.mesh, model.forms,
                        {"excess_length": model.cell_excess_lengths})
        if kept:
            w = model.forms.w.x.array
            current = w.copy()
            for entry in kept:
                w[:] = self.store.load_state(entry)["w"]
                xdmf.write(entry["eps_r"])
            w[:] = current
        return xdmf

    def branch(self, name: str, phase: str, level, start_state: dict, start: float,
               marks: list, tags: dict | None = None) -> dict:
        """Run (or resume, or reuse) one path from the state `start_state` (a state file's
        arrays) at load `start` through every mark; its record is written at each mark and
        returned. `tags`: the `cycle` and `stage` of a load program's branch."""
        tags = tags or {}
        start_hash = self.model.state_hash(start_state)
        resume = self.store.resume(name, marks, start_hash)
        if resume is not None and resume.complete:
            self.progress(f"  {name}: finished earlier, reused")
            self.store.invocation["reused"].append(name)
            if len(resume.marks_done) == len(resume.record["marks_done"]):
                return resume.record
            return self._record(name, phase, level, start_hash, "complete", None, resume.states,
                                resume.marks_done, resume.solver, resume.wall_s, tags)
        states, done, solver, wall = self._begin(name, resume, start_state, start)
        cont = self.cont
        xdmf = self._xdmf(name, states)
        self.recorder.start(name, phase, level, len(states), xdmf, tags)
        before, t0 = cont.stats.snapshot(), time.perf_counter()
        kept, states = len(states), list(states)
        skip = 1 if kept else 0             # a resumed path starts at its last kept state

        def so_far():
            """Every state of the branch so far (each converted once), counts and wall."""
            states.extend(st.to_dict() for st in cont.states[skip + len(states) - kept:])
            return (list(states), Stats.total([solver, cont.stats.since(before).to_dict()])
                    .to_dict(), wall + time.perf_counter() - t0)

        error = None
        try:
            for mark in marks[len(done):]:
                cont.run(mark)
                all_states, counts, elapsed = so_far()
                done = done + [{"load": mark, "n_states": len(all_states), "solver": counts,
                                "wall_s": elapsed}]
                self.store.write(self._record(name, phase, level, start_hash, "partial", None,
                                              all_states, done, counts, elapsed, tags))
        except ContinuationError as err:
            error = err.to_dict()
            self.progress(f"  {name}: STOPPED: {err}")
        if xdmf is not None:
            xdmf.close()
        extra = {}
        if phase == "recovery" and not error:
            extra["perturbation_return"] = perturbation_test(cont)
        all_states, counts, elapsed = so_far()
        rec = self._record(name, phase, level, start_hash, "failed" if error else "complete",
                           error, all_states, done, counts, elapsed, tags) | extra
        self.store.write(rec)
        self._report(rec)
        return rec

    def _begin(self, name, resume, start_state, start) -> tuple[list, list, dict, float]:
        """Start the continuation at the branch's start, or where a resumed branch stopped;
        returns the kept states, marks done, solver counts and wall time."""
        if resume is None:
            self.store.invocation["computed"].append(name)
            self.cont.begin(self.model.start_from(start_state), start)
            return [], [], Stats().to_dict(), 0.0
        last = resume.states[-1]
        self.progress(f"  {name}: resuming at eps_r = {last['eps_r']:.4f}")
        self.store.invocation["resumed"].append(name)
        self.cont.begin(self.model.start_from(self.store.load_state(last)), last["eps_r"],
                        State.from_dict(last))
        return resume.states, resume.marks_done, resume.solver, resume.wall_s

    def _report(self, rec: dict):
        last = rec["states"][-1]
        self.progress(f"  {rec['name']}: {len(rec['states']) - 1} steps to eps_r = "
                      f"{last['eps_r']:.3f}, energy {last['energy']:.3e}, max|u| "
                      f"{last['max_displacement']:.3e}, "
                      f"{'FLAGGED' if last['flagged'] else 'certified'} ({rec['wall_s']:.1f} s)")

    @staticmethod
    def _record(name, phase, level, start_hash, status, error, states, marks_done, solver,
                wall, tags=None) -> dict:
        return BranchRecord(name, phase, level, status, states, error, start_hash, wall,
                            solver, marks_done, **(tags or {})).to_dict()

    def run(self) -> dict:
        """The whole program (static or dynamic path); returns the results document."""
        if self.scene["solver"]["path"] == "dynamic":
            return _run_dynamic(self)
        model = self.model
        self.progress(f"{network_label(self.scene)}: "
                      f"{len(model.net.segments)} segments, {len(model.net.attachment)} "
                      f"attachment nodes, {model.forms.V.dofmap.index_map.size_global * 3} dofs")
        program = self.scene["load"]["program"]
        if program == "train_sweep":
            records = train_sweep(self)
        elif (self.scene["load"]["contract_order"], self.scene["load"]["recover_order"]) != \
                ("together", "together"):
            records = ordered_inclusions(self)
        else:
            contraction = self.contract()
            records = [contraction] + [self.recover(level, contraction) for level in
                                       self.levels if self.scene["load"]["recovery"]]
            if program == "cycles":
                records += cycles(self, records)
        summary = [_level_summary(r) for r in records if r["phase"] == "recovery"]
        probes = self.probes(records) if self.scene["probe"]["enabled"] else None
        doc = self._document(records, summary, model.effects())
        return doc if probes is None else doc | {"probes": probes}

    def probes(self, records: list) -> list[dict]:
        """Probe stiffness (experiment/probe.py) of the states of probe.at, in the order
        virgin, contracted, recovered; computed anew at every invocation (two solves each)."""
        strain, at = self.scene["probe"]["strain"], self.scene["probe"]["at"]
        out = []
        if "virgin" in at:
            virgin = {"w": np.zeros_like(self.cont.x.array)}
            out.append({"at": "virgin", "level": None,
                        **probe(self.model, self.cont, virgin, 0.0, strain)})
        for phase, name in (("contraction", "contracted"), ("recovery", "recovered")):
            if name not in at:
                continue
            for r in records:
                if r["phase"] == phase and r["status"] == "complete":
                    for state in self._probed_states(r):
                        level = r["level"] if phase == "recovery" else state["eps_r"]
                        out.append({"at": name, "level": level, **program_tags(r),
                                    **probe(self.model, self.cont,
                                            self.store.load_state(state), state["eps_r"],
                                            strain)})
        for p in out:
            self.progress(f"  probe ({p['at']}{'' if p['level'] is None else ' ' + str(p['level'])}"
                          f"): stiffness {p['stiffness']:.6g} (energy: "
                          f"{p['stiffness_from_energy']:.6g}), "
                          f"{'certified' if p['certified'] else 'NOT certified'}")
        return out

    def _probed_states(self, record: dict) -> list[dict]:
        """The states of a branch that are probed: a recovery's end; of the contraction
        through every level its state at each level, of a later contraction branch its end;
        a contracted state only with every inclusion at the level."""
        if record["phase"] == "recovery":
            return record["states"][-1:]
        states = record["states"] if record["name"] == "contraction" else record["states"][-1:]
        return [s for s in states if s["eps_r"] in self.levels and np.array_equal(
            s.get("inclusion_strains", [s["eps_r"]]), self.model.ratios * s["eps_r"])]

    def contract(self) -> dict:
        """Phase 1: the contraction from the reference through every level."""
        return self.branch("contraction", "contraction", None,
                           {"w": np.zeros_like(self.cont.x.array)}, 0.0,
                           marks(0.0, self.levels[-1], self.scene["load"]["record_every"],
                                  self.levels))

    def recover(self, level: float, contraction: dict) -> dict:
        """Phase 2: the recovery to eps_r = 0 from the contraction's state at `level`."""
        at = [s for s in contraction["states"] if abs(s["eps_r"] - level) < MARK_TOL]
        name = f"recovery_{level:.{LEVEL_DECIMALS}f}"
        if not at:
            return BranchRecord(name, "recovery", level, "not_started", error={
                "message": f"contraction did not reach {level}"}).to_dict()
        return self.branch(name, "recovery", level, self.store.load_state(at[-1]), level,
                           marks(level, 0.0, self.scene["load"]["record_every"]))

    def _document(self, records, summary, effects) -> dict:
        """The results document of the run from its branch records."""
        self.timing["total"] = time.perf_counter() - self.t_start
        self.store.finish(self.timing["total"])
        dofs = self.model.forms.V.dofmap.index_map.size_global * 3
        solver = Stats.total([r["solver"] for r in records if "solver" in r]).summary(dofs)
        return {"identity": self.store.identity, "effects": effects, "timing": self.timing,
                "solver": solver,
                "invocations": self.store.invocations, "files": self.files,
                "states": [st for r in records for st in r["states"]], "recoveries": summary,
                "branches": [{k: r.get(k) for k in ("name", "status", "level", "error",
                                                    "wall_s")} for r in records],
                "error": next((r["error"] for r in records if r["status"] != "complete"), None)}


SUMMARY_KEYS = ("eps_r", "energy", "residual", "newton_correction", "displacement_error_bound",
                "negative_eigenvalues", "min_eigenvalue", "flagged", "max_displacement",
                "excess_length_2Lf", "tension_fraction_2Lf", "compression_fraction_2Lf")


def _level_summary(r: dict) -> dict:
    """The results document's `recoveries` entry of one static recovery record."""
    events = r.get("events", [])
    return program_tags(r) | {
        "level": r["level"], "status": r["status"],
        "final": {k: r["states"][-1][k] for k in SUMMARY_KEYS} if r["states"] else None,
        "perturbation_return": r.get("perturbation_return"), "path": r.get("path"),
        "snaps": sum(e["event"] == "snap" for e in events),
        "path_jump_rejections": sum(e["event"] == "path_jump_rejected" for e in events),
        "error": r.get("error")}


def run(scene: dict, out: Path, comm=MPI.COMM_WORLD, progress=print,
        step_progress=None) -> dict:
    """Contraction through all levels, then recovery from each; returns the results document.

    progress(line) reports each branch; step_progress(line), if given, each accepted state."""
    return NetworkProgram(scene, out, comm, progress, step_progress).run()


def _run_dynamic(prog: NetworkProgram) -> dict:
    """Each level on its own: smooth-step contraction ramp + hold, then recovery ramp + hold,
    each end state certified and compared with a static re-solve started from it. Dynamic
    branches are recomputed on every invocation (they are deterministic)."""
    from fenics_fiber.solver.dynamics import DynamicPath
    scene, model, cont, progress = prog.scene, prog.model, prog.cont, prog.progress
    dyn = DynamicPath(cont, scene["dynamics"])
    records = []
    for level in prog.levels:
        for phase, start, end in (("contraction", 0.0, level), ("recovery", level, 0.0)):
            rec = _dynamic_branch(prog, dyn, phase, level, start, end)
            records.append(rec)
            last = rec["states"][-1]
            sr = rec.get("static_resolve", {})
            progress(f"  {rec['name']}: end energy {last['energy']:.3e}, kinetic "
                     f"{last.get('kinetic_energy', 0):.2e}, max|u| "
                     f"{last['max_displacement']:.3e}; static re-solve: energy "
                     f"{sr.get('static_state', {}).get('energy', float('nan')):.3e}, "
                     f"difference {sr.get('difference_norm', float('nan')):.2e} "
                     f"({100 * sr.get('rigid_fraction', float('nan')):.1f}% rigid) "
                     f"({rec['wall_s']:.1f} s)")
            if rec["error"]:
                break
    prog.timing["dynamics"] = dyn.stats
    summary = [_dynamic_summary(r) for r in records if r["phase"] == "recovery"]
    return prog._document(records, summary, model.effects() | {"path": "implicit dynamics"})


def _dynamic_branch(prog, dyn, phase, level, start, end) -> dict:
    """One dynamic ramp + hold from the current state (zero for a contraction)."""
    model, cont = prog.model, prog.cont
    name = f"dynamic_{phase}_{level:.{LEVEL_DECIMALS}f}"
    prog.store.invocation["computed"].append(name)
    prog.recorder.start(name, phase, level)
    start_w = np.zeros_like(cont.x.array) if phase == "contraction" else cont.x.array.copy()
    if phase == "contraction":
        model.start_from({"w": start_w})       # each level contracts the virgin matrix
    cont.begin(start_w, start)
    model.set_load(start)
    cont.problem.lam = start
    before, t0 = cont.stats.snapshot(), time.perf_counter()

    def on_state(state, t, kinetic):
        state.extra.update({"time": t, "kinetic_energy": kinetic})
        cont.states.append(state)
        cont.on_accept(state)

    error, info = None, {}
    on_state(cont.certify(start, 0, 0.0, "initial"), 0.0, 0.0)
    try:
        info = dyn.ramp(start, end, on_state, prog.scene["load"]["record_every"])
    except RuntimeError as err:
        error = {"message": str(err)}
    rec = BranchRecord(name, phase, level, "failed" if error else "complete",
                       [st.to_dict() for st in cont.states], error, content_hash(start_w),
                       **info)
    if not error:
        rec.static_resolve = _end_check(model, cont, end)
        if phase == "recovery":
            rec.perturbation_return = perturbation_test(cont)
    rec.solver = cont.stats.since(before).to_dict()
    rec.wall_s = time.perf_counter() - t0
    record = rec.to_dict()
    prog.store.write(record)
    return record


def _end_check(model, cont, load) -> dict:
    """Static re-solve from the dynamic end state (Newton, then the proximal iteration if
    Newton fails); the difference split into rigid motion."""
    from fenics_fiber.solver.dynamics import rigid_split
    x_dyn = cont.x.array.copy()
    dyn_state = cont.states[-1]
    ok, n, how = cont.relax(load)
    if not ok:
        cont.x.array[:] = x_dyn
        return {"converged": False, "how": how}
    static = cont.certify(load, n, 0.0, "static_resolve")
    static.extra.update(model.observables())
    d = (cont.x.array - x_dyn).reshape(-1, 3)
    u_dyn = x_dyn.reshape(-1, 3)[:, :2]
    split = rigid_split(d[:, :2], d[:, 2], model.X + u_dyn, model.c)
    cont.x.array[:] = x_dyn               # the dynamic path goes on from its own state
    return {"converged": True, "how": how, "static_state": static.to_dict(), **split,
            "energy_difference": dyn_state.energy - static.energy}


def _dynamic_summary(r: dict) -> dict:
    """The results document's `recoveries` entry of one dynamic recovery record."""
    sr = r.get("static_resolve", {})
    return {"level": r["level"], "status": r["status"],
            "final": {k: r["states"][-1].get(k) for k in
                      ("eps_r", "energy", "kinetic_energy", "residual",
                       "displacement_error_bound", "negative_eigenvalues",
                       "min_eigenvalue", "flagged", "max_displacement",
                       "excess_length_2Lf")},
            "static_resolve": {k: v for k, v in sr.items() if k != "static_state"} | {
                k: sr.get("static_state", {}).get(k)
                for k in ("energy", "max_displacement", "excess_length_2Lf",
                          "negative_eigenvalues", "flagged")},
            "perturbation_return": r.get("perturbation_return"),
            "error": r.get("error")}
