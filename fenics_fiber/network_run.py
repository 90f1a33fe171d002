"""The paper's experiment on one network: contraction of the inclusion and recovery from each level.

Rigid-inclusion limit: the attachment nodes follow u = -eps_r (X - c), theta = 0 (engineering
radial strain eps_r); the outer boundary is free. The load parameter of the continuation is
eps_r itself. One contraction path runs through all levels (a state is recorded at least every
`load.record_every`), its state at each level is checkpointed (memory and DIR/checkpoints/),
and every recovery branches from that checkpoint back to eps_r = 0. A branch that cannot pass
a load level stops with its error and keeps its converged states; the other branches still
run. Rerunning into the same DIR skips finished branches (DIR/branches/*.json).
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI

from . import beam, compat, network
from .continuation import Continuation, ContinuationError
from .io import BeamXDMF, save_array, save_arrays, save_network, write_json
from .network_mesh import ATTACHMENT_TAG, mesh_network
from .scene import fingerprint

REGION = 2.0     # L_f: radial size of the region of interest for excess_length_2Lf


class NetworkModel:
    """Network, fiber mesh, beam forms and the rigid-inclusion Dirichlet data of a scene."""

    def __init__(self, scene: dict, comm=MPI.COMM_WORLD):
        p, inc = scene["network"], scene["inclusion"]
        self.scene = scene
        t0 = time.perf_counter()
        self.net = network.scene_network(scene)
        self.timing = {"generate": time.perf_counter() - t0}
        t0 = time.perf_counter()
        meshes = mesh_network(self.net, p["elements_per_segment"], comm, inclusion=False,
                              order=1)
        self.timing["mesh"] = time.perf_counter() - t0
        self.mesh = meshes.fibers
        self.forms = beam.build(self.mesh, scene["material"], scene["model"])
        V = self.forms.V
        self.c = np.asarray(self.net.center)
        vt = meshes.fiber_vertices
        attached = vt.indices[vt.values == ATTACHMENT_TAG]
        self.attached_blocks = compat.locate_vertex_dofs(V, attached)
        X = V.tabulate_dof_coordinates()[:, :2]
        self._attached_X = X[self.attached_blocks] - self.c
        self.g = dolfinx.fem.Function(V)
        self.ports = None
        if inc["model"] == "rigid":
            self.bcs = [dolfinx.fem.dirichletbc(self.g, self.attached_blocks)]
        else:
            self.bcs = []
        if p["boundary"] == "clamped":
            vx = compat.vertex_coordinates_by_vertex(self.mesh)
            edge = np.flatnonzero(np.abs(vx).max(axis=1) > 0.5 * p["domain_size"] - 0.5)
            self.clamped_blocks = compat.locate_vertex_dofs(V, edge)
            self.bcs.append(dolfinx.fem.dirichletbc(dolfinx.fem.Function(V),
                                                    self.clamped_blocks))
        self._fibers(meshes.fiber_cells, X)
        if inc["model"] == "compliant":
            self._compliant(inc, comm)

    def _compliant(self, inc, comm):
        """Port stiffness of the elastic disk at the attachment nodes (fenics_fiber.inclusion)."""
        from .inclusion import port_stiffness
        t0 = time.perf_counter()
        S = port_stiffness(self.net, inc["stiffness_ratio"], self.scene["material"]["EA"],
                           inc["poisson"], comm, inc["mesh_size"] or None)
        blocks = self.node_block[self.net.attachment]
        dofs = (3 * blocks[:, None] + np.arange(3)).ravel().astype(np.int32)
        rel = self.net.nodes[self.net.attachment] - self.c

        def target(eps):
            q = np.zeros((len(blocks), 3))
            q[:, :2] = -eps * rel
            return q.ravel()
        self.ports = (dofs, S, target)
        self.timing["inclusion"] = time.perf_counter() - t0

    def _fibers(self, cell_tags, X):
        """Per-segment data: end-node dof blocks, reference midpoint radius, cell -> segment."""
        mesh, V = self.mesh, self.forms.V
        mesh.topology.create_connectivity(1, 0)
        n_cells = mesh.topology.index_map(1).size_local
        c2v = np.asarray(mesh.topology.connectivity(1, 0).array).reshape(-1, 2)[:n_cells]
        self.cell_blocks = compat.cell_dofs(V)       # vertex dofs first (basix ordering)
        vertex_block = dict(zip(c2v.ravel().tolist(),
                                self.cell_blocks[:, :2].ravel().tolist()))
        vx = compat.vertex_coordinates_by_vertex(mesh)
        index = {tuple(x): v for v, x in enumerate(vx)}
        self.node_block = np.array([vertex_block[index[tuple(x)]] for x in self.net.nodes])
        self.seg_blocks = self.node_block[self.net.segments]             # (m, 2)
        mid = self.net.nodes[self.net.segments].mean(axis=1)
        self.seg_r = np.hypot(*(mid - self.c).T) - self.net.radius      # r_f, Lagrangian
        order = np.argsort(cell_tags.indices)
        self.cell_segment = cell_tags.values[order] - 1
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

    def set_load(self, eps: float):
        a = self.g.x.array
        b = self.attached_blocks
        a[3 * b] = -eps * self._attached_X[:, 0]
        a[3 * b + 1] = -eps * self._attached_X[:, 1]
        a[3 * b + 2] = 0.0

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
        return {"w": self.forms.w.x.array.copy(), "xi": self.excess_lengths(),
                "N": self.axial_forces(), "energy": self._per_segment(self._energy_form)}

    def save_fibers(self, path: Path):
        """The reference data the metrics need (fenics_fiber.metrics.FiberGeometry)."""
        save_arrays(path, X=self.X, cell_blocks=self.cell_blocks,
                    cell_segment=self.cell_segment, seg_blocks=self.seg_blocks,
                    seg_length=self.seg_length, center=self.c,
                    radius=np.float64(self.net.radius),
                    domain_size=np.float64(self.net.domain_size),
                    fiber_length=np.float64(self.scene["network"]["fiber_length"]))

    def cell_excess_lengths(self) -> np.ndarray:
        """Each cell carries its segment's excess length (XDMF cell data)."""
        return self.excess_lengths()[self.cell_segment]

    def observables(self, fibers: dict | None = None) -> dict:
        """Scene observables of the current state; `fibers` = its fiber_state(), if at hand."""
        fibers = fibers or self.fiber_state()
        u = fibers["w"].reshape(-1, 3)[:, :2]
        xi, N = fibers["xi"], fibers["N"]
        region = (self.seg_r >= 0) & (self.seg_r < REGION)
        m = self.scene["metrics"]
        threshold = max(m["tension_threshold"] * np.abs(N).max(), m["force_floor"])
        L_t = self.seg_length[region].sum()
        return {"max_displacement": float(np.hypot(*u.T).max()),
                "excess_length_2Lf": float(xi[region].sum()),
                "tension_fraction_2Lf": float(self.seg_length[region & (N > threshold)].sum()
                                              / L_t),
                "compression_fraction_2Lf": float(
                    self.seg_length[region & (N < -threshold)].sum() / L_t),
                "force_threshold": float(threshold)}

    def effects(self) -> dict:
        s = self.scene
        return {"geometry": f"network, seed {s['network']['seed']}, "
                            f"{len(self.net.segments)} segments x "
                            f"{s['network']['elements_per_segment']} elements",
                "kinematics": s["model"]["kinematics"],
                "forms": ["beam_residual", "beam_jacobian", "strain_energy", "internal_force",
                          "contour_length"]
                         + (["axial_force_output"] if s["output"]["xdmf"] else []),
                "supports": f"{s['network']['boundary']} outer boundary",
                "loads": ["rigid inclusion: prescribed radial contraction at "
                          f"{len(self.net.attachment)} attachment nodes"] if not self.ports
                         else ["thermal contraction of the elastic inclusion"],
                "stability": "MUMPS inertia + lowest eigenpair" if s["solver"]["stability"]
                             else "off",
                "stabilisation": s["solver"]["stabilisation"],
                "inclusion": s["inclusion"]["model"] + (
                    f" (stiffness ratio {s['inclusion']['stiffness_ratio']:g}, condensed at "
                    f"{len(self.net.attachment)} ports)" if self.ports else ""),
                "network": network.statistics(self.net),
                "metrics": ["max_displacement", "excess_length_2Lf", "tension_fraction_2Lf",
                            "compression_fraction_2Lf"]}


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


def _marks(start: float, end: float, every: float, levels=()) -> list[float]:
    """Load targets from start to end (either direction): every `every`, plus levels."""
    n = max(int(np.ceil(abs(end - start) / every - 1e-9)), 1)
    pts = set(np.round(np.linspace(start, end, n + 1)[1:], 12).tolist())
    lo, hi = min(start, end), max(start, end)
    pts |= {round(x, 12) for x in levels if lo < x <= hi}
    return sorted(pts, reverse=end < start)


def run(scene: dict, out: Path, comm=MPI.COMM_WORLD, progress=print,
        step_progress=None) -> dict:
    """Contraction through all levels, then recovery from each; returns the results document.

    progress(line) reports each branch; step_progress(line), if given, each accepted state."""
    step_progress = step_progress or (lambda line: None)
    t_start = time.perf_counter()
    load = scene["load"]
    # a rerun reuses a finished branch only if it was made by the same scene (and file)
    scene_hash = fingerprint(scene) + (hashlib.sha1(
        Path(scene["network"]["file"]).read_bytes()).hexdigest() if scene["network"]["file"]
        else "")
    levels = sorted(set(load["levels"]))
    model = NetworkModel(scene, comm)
    save_network(model.net, out / "network.geom.json", scene["network"])
    (out / "checkpoints").mkdir(exist_ok=True)
    (out / "branches").mkdir(exist_ok=True)
    if scene["output"]["xdmf"]:
        (out / "xdmf").mkdir(exist_ok=True)
    model.save_fibers(out / "fibers.npz")
    ctx = {"phase": "contraction", "level": None, "xdmf": None, "name": "contraction"}

    def on_accept(state):
        state.extra.update({"phase": ctx["phase"], "eps_r": state.load, "level": ctx["level"],
                            "flagged": not state.stable if state.stable is not None
                            else not state.certified})
        fibers = model.fiber_state()
        state.extra.update(model.observables(fibers))
        tag = (f"t_{state.extra['time']:.4f}" if "time" in state.extra
               else f"eps_{state.load:.6f}")
        state.extra["state_file"] = f"states/{ctx['name']}/{tag}.npz"
        save_arrays(out / state.extra["state_file"], **fibers)
        if ctx["xdmf"] is not None:
            ctx["xdmf"].write(state.load)
        step_progress(f"    {ctx['phase']} (level {ctx['level']}) eps_r = {state.load:.4f}: "
                      f"{state.iterations} Newton iterations, "
                      f"{'FLAGGED' if state.extra['flagged'] else 'certified'}")

    t0 = time.perf_counter()
    cont = Continuation(model.forms, model.bcs, model.set_load, None, scene["solver"], comm,
                        on_accept=on_accept, ports=model.ports)
    timing = dict(model.timing, compile=time.perf_counter() - t0)

    def record(name, status, error, wall, events, states):
        return {"name": name, "phase": ctx["phase"], "level": ctx["level"], "status": status,
                "error": error, "scene_hash": scene_hash, "wall_s": wall, "events": events,
                "path": {"min_eigenvalue": min((s["min_eigenvalue"] for s in states
                                                if s["min_eigenvalue"] is not None),
                                               default=None),
                         "max_negative_eigenvalues": max((s["negative_eigenvalues"] or 0
                                                          for s in states), default=0)},
                "states": states}

    def branch(name, start_x, start, end, targets):
        """Run one path; returns its record (also written to DIR/branches/NAME.json).

        The contraction writes a partial record and a checkpoint at every level, so a run
        that was killed resumes from its last level."""
        path = out / "branches" / f"{name}.json"
        ctx["name"] = name
        saved_states, saved_events, saved_wall = [], [], 0.0
        earlier = json.loads(path.read_text()) if path.exists() else None
        if earlier and earlier.get("scene_hash") == scene_hash:
            if earlier["status"] == "complete":
                progress(f"  {name}: finished earlier, skipped")
                return earlier
            resume = earlier["states"][-1]["eps_r"] if earlier["states"] else None
            ckpt = out / "checkpoints" / f"{name}_{resume:.4f}.npy" if resume else None
            if earlier["status"] == "partial" and ckpt is not None and ckpt.exists():
                progress(f"  {name}: resuming from the checkpoint at eps_r = {resume:.4f}")
                saved_states, saved_events = earlier["states"], earlier["events"]
                saved_wall = earlier["wall_s"]
                start_x, start = np.load(ckpt), resume
                targets = [t for t in targets if (t - resume) * (end - start) > 1e-12]
        ctx["xdmf"] = BeamXDMF(out / "xdmf" / f"{name}.xdmf", model.mesh, model.forms,
                               {"excess_length": model.cell_excess_lengths}) \
            if scene["output"]["xdmf"] else None
        cont.begin(start_x, start)
        first_event = len(cont.stats.events)
        t0 = time.perf_counter()
        error = None

        def states_so_far():
            new = [st.to_dict() for st in cont.states]
            return saved_states + (new[1:] if saved_states else new)   # resume: no duplicate

        try:
            for target in targets:
                cont.run(target)
                if ctx["phase"] == "contraction" and any(abs(target - lv) < 1e-12
                                                         for lv in levels):
                    save_array(out / "checkpoints" / f"{name}_{target:.4f}.npy", cont.x.array)
                    write_json(path, record(name, "partial", None, saved_wall +
                                            time.perf_counter() - t0, saved_events +
                                            cont.stats.events[first_event:], states_so_far()))
        except ContinuationError as err:
            error = {"message": str(err), "load": err.load, "last_converged_load": err.last_load}
            progress(f"  {name}: STOPPED: {err}")
        if ctx["xdmf"] is not None:
            ctx["xdmf"].close()
        rec = record(name, "failed" if error else "complete", error,
                     saved_wall + time.perf_counter() - t0,
                     saved_events + cont.stats.events[first_event:], states_so_far())
        if ctx["phase"] == "recovery" and not error:
            rec["perturbation_return"] = perturbation_test(cont)
        write_json(path, rec)
        last = rec["states"][-1]
        progress(f"  {name}: {len(rec['states']) - 1} steps to eps_r = {last['eps_r']:.3f}, "
                 f"energy {last['energy']:.3e}, max|u| {last['max_displacement']:.3e}, "
                 f"{'FLAGGED' if last['flagged'] else 'certified'} ({rec['wall_s']:.1f} s)")
        return rec

    if scene["solver"]["path"] == "dynamic":
        return _run_dynamic(scene, out, model, cont, ctx, levels, timing, t_start, progress)
    records = []
    zero = np.zeros_like(cont.x.array)
    progress(f"network seed {scene['network']['seed']}: {len(model.net.segments)} segments, "
             f"{len(model.net.attachment)} attachment nodes, "
             f"{model.forms.V.dofmap.index_map.size_global * 3} dofs")
    contraction = branch("contraction", zero, 0.0, levels[-1],
                         _marks(0.0, levels[-1], load["record_every"], levels))
    records.append(contraction)
    reached = {round(s["eps_r"], 12) for s in contraction["states"]}
    if load["recovery"]:
        for level in levels:
            ckpt = out / "checkpoints" / f"contraction_{level:.4f}.npy"
            if round(level, 12) not in reached or not ckpt.exists():
                records.append({"name": f"recovery_{level:.4f}", "phase": "recovery",
                                "level": level, "status": "not_started", "states": [],
                                "error": {"message": f"contraction did not reach {level}"}})
                continue
            ctx.update(phase="recovery", level=level)
            records.append(branch(f"recovery_{level:.4f}", np.load(ckpt), level, 0.0,
                                  _marks(level, 0.0, load["record_every"])))
    timing["total"] = time.perf_counter() - t_start
    summary = [{"level": r["level"], "status": r["status"],
                "final": {k: r["states"][-1][k] for k in
                          ("eps_r", "energy", "residual", "newton_correction",
                           "displacement_error_bound", "negative_eigenvalues",
                           "min_eigenvalue", "flagged", "max_displacement",
                           "excess_length_2Lf", "tension_fraction_2Lf",
                           "compression_fraction_2Lf")} if r["states"] else None,
                "perturbation_return": r.get("perturbation_return"),
                "path": r.get("path"),
                "snaps": sum(e["event"] == "snap" for e in r.get("events", [])),
                "cutbacks_or_rejections": sum(e["event"] == "path_jump_rejected"
                                              for e in r.get("events", [])),
                "error": r.get("error")}
               for r in records if r["phase"] == "recovery"]
    return _document(model, cont, records, summary, timing, model.effects())


def _document(model, cont, records, summary, timing, effects) -> dict:
    """The results document of a network run from its branch records."""
    return {"effects": effects, "timing": timing,
            "solver": cont.stats.summary(model.forms.V.dofmap.index_map.size_global * 3),
            "states": [st for r in records for st in r["states"]], "recoveries": summary,
            "branches": [{k: r.get(k) for k in ("name", "status", "level", "error", "wall_s")}
                         for r in records],
            "error": next((r["error"] for r in records if r["status"] != "complete"), None)}


def _run_dynamic(scene, out, model, cont, ctx, levels, timing, t_start, progress) -> dict:
    """Each level on its own: smooth-step contraction ramp + hold, then recovery ramp + hold,
    each end state certified and compared with a static re-solve started from it."""
    from .dynamics import DynamicPath, rigid_split
    dyn = DynamicPath(cont, scene["dynamics"])
    X = model.X
    every = scene["load"]["record_every"]
    records = []

    def end_check(load):
        """Static re-solve from the dynamic end state (Newton, then the proximal iteration if
    Newton fails); the difference split into rigid motion."""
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
        split = rigid_split(d[:, :2], d[:, 2], X + u_dyn, model.c)
        cont.x.array[:] = x_dyn               # the dynamic path goes on from its own state
        return {"converged": True, "how": how, "static_state": static.to_dict(), **split,
                "energy_difference": dyn_state.energy - static.energy}

    for level in levels:
        for phase, start, end in (("contraction", 0.0, level), ("recovery", level, 0.0)):
            name = f"dynamic_{phase}_{level:.4f}"
            ctx.update(phase=phase, level=level, xdmf=None, name=name)
            if phase == "contraction":
                cont.begin(np.zeros_like(cont.x.array), 0.0)
            else:
                cont.begin(cont.x.array.copy(), level)
            model.set_load(start)
            cont.problem.lam = start
            t0 = time.perf_counter()

            def on_state(state, t, kinetic):
                state.extra.update({"time": t, "kinetic_energy": kinetic})
                cont.states.append(state)
                cont.on_accept(state)

            error = None
            on_state(cont.certify(start, 0, 0.0, "initial"), 0.0, 0.0)
            try:
                info = dyn.ramp(start, end, on_state, every)
            except RuntimeError as err:
                error = {"message": str(err)}
                info = {}
            rec = {"name": name, "phase": phase, "level": level,
                   "status": "failed" if error else "complete", "error": error,
                   "wall_s": time.perf_counter() - t0, **info,
                   "states": [st.to_dict() for st in cont.states]}
            if not error:
                rec["static_resolve"] = end_check(end)
                if phase == "recovery":
                    rec["perturbation_return"] = perturbation_test(cont)
            write_json(out / "branches" / f"{name}.json", rec)
            records.append(rec)
            last = rec["states"][-1]
            sr = rec.get("static_resolve", {})
            progress(f"  {name}: end energy {last['energy']:.3e}, kinetic "
                     f"{last.get('kinetic_energy', 0):.2e}, max|u| "
                     f"{last['max_displacement']:.3e}; static re-solve: energy "
                     f"{sr.get('static_state', {}).get('energy', float('nan')):.3e}, "
                     f"difference {sr.get('difference_norm', float('nan')):.2e} "
                     f"({100 * sr.get('rigid_fraction', float('nan')):.1f}% rigid) "
                     f"({rec['wall_s']:.1f} s)")
            if error:
                break
    timing["total"] = time.perf_counter() - t_start
    timing["dynamics"] = dyn.stats
    summary = [{"level": r["level"], "status": r["status"],
                "final": {k: r["states"][-1].get(k) for k in
                          ("eps_r", "energy", "kinetic_energy", "residual",
                           "displacement_error_bound", "negative_eigenvalues",
                           "min_eigenvalue", "flagged", "max_displacement",
                           "excess_length_2Lf")},
                "static_resolve": {k: v for k, v in r.get("static_resolve", {}).items()
                                   if k != "static_state"} | {
                    k: r.get("static_resolve", {}).get("static_state", {}).get(k)
                    for k in ("energy", "max_displacement", "excess_length_2Lf",
                              "negative_eigenvalues", "flagged")},
                "perturbation_return": r.get("perturbation_return"),
                "error": r.get("error")}
               for r in records if r["phase"] == "recovery"]
    return _document(model, cont, records, summary, timing,
                     model.effects() | {"path": "implicit dynamics"})
