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

import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fenics_fiber.experiment.branch_store import MARK_TOL, BranchStore
from fenics_fiber.experiment.dynamic_program import run_dynamic
from fenics_fiber.experiment.network_report import effects, observables
from fenics_fiber.experiment.probe import probe
from fenics_fiber.experiment.programs import marks, program_tags, run_program
from fenics_fiber.experiment.records import BranchRecord
from fenics_fiber.experiment.tasks import wait_for_all
from fenics_fiber.io.files import read_json
from fenics_fiber.io.xdmf import BeamXDMF
from fenics_fiber.model.network import NetworkModel
from fenics_fiber.network.cut import network_label
from fenics_fiber.network.files import save_network
from fenics_fiber.scene_schema import LEVEL_DECIMALS
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.solver.records import ContinuationError, State, Stats
from fenics_fiber.typed_scene import Scene, as_dict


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
        state.extra.update(observables(self.model, fibers))
        state.extra.update(self.store.save_state(self.name, self.index, fibers))
        self.index += 1
        if self.xdmf is not None:
            self.xdmf.write(state.load)
        self.step_progress(f"    {self.phase} (level {self.level}) eps_r = {state.load:.4f}: "
                           f"{state.iterations} Newton iterations, "
                           f"{'FLAGGED' if state.extra['flagged'] else 'certified'}")


class NetworkProgram:
    """Contraction through all levels, then recovery from each, into one run directory."""

    def __init__(self, scene: Scene, out: Path, comm=MPI.COMM_WORLD, progress=print,
                 step_progress=None, writer: bool = True):
        """writer: this process claims DIR and writes its run files (run.json, the network,
        fibers.npz); False for the other ranks of a run on several, which only solve
        branches into the claimed DIR."""
        self.scene, self.out, self.progress = scene, Path(out), progress
        self.on_mark = None     # on_mark(record): after a branch's record is written at a mark
        self.t_start = time.perf_counter()
        self.levels = sorted(scene.load.levels)
        # a bad network fails before DIR is claimed
        self.model = NetworkModel(scene, comm, warn=progress)
        self.store = BranchStore(self.out, scene.identity(), scene.to_dict(), progress)
        self.files = {}
        if writer:
            self.store.claim()
            save_network(self.model.net, self.out / "network.geom.json",
                         as_dict(scene.network))
            if scene.output.xdmf:
                (self.out / "xdmf").mkdir(exist_ok=True)
            self.files = {"fibers.npz": self.model.save_fibers(self.out / "fibers.npz")}
        else:
            self.store.invocation = {"computed": [], "resumed": [], "reused": []}
        self.recorder = StateRecorder(self.model, self.store,
                                      step_progress or (lambda line: None))
        t0 = time.perf_counter()
        self.cont = Continuation(self.model.forms, self.model.bcs, self.model.set_load, None,
                                 scene.solver, comm, on_accept=self.recorder,
                                 terms=self.model.terms, event_hook=self.model.events)
        self.recorder.cont = self.cont
        self.timing = dict(self.model.timing, compile=time.perf_counter() - t0)

    def _xdmf(self, name: str, kept: list) -> BeamXDMF | None:
        """The branch's XDMF, with the kept states of a resumed branch written first."""
        if not self.scene.output.xdmf:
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
                partial = self._record(name, phase, level, start_hash, "partial", None,
                                       all_states, done, counts, elapsed, tags)
                self.store.write(partial)
                if self.on_mark is not None:
                    self.on_mark(partial)
        except ContinuationError as err:
            error = err.to_dict()
            self.progress(f"  {name}: STOPPED: {err}")
        if xdmf is not None:
            xdmf.close()
        extra = {}
        if phase == "recovery" and not error:
            extra["perturbation_return"] = cont.perturbation_return()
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
        if self.scene.solver.path == "dynamic":
            return run_dynamic(self)
        model = self.model
        self.announce()
        records = run_program(self)
        summary = [_level_summary(r) for r in records if r["phase"] == "recovery"]
        probes = self.probes(records) if self.scene.probe.enabled else None
        doc = self._document(records, summary, effects(model))
        return doc if probes is None else doc | {"probes": probes}

    def announce(self):
        """The run's first line: the network and its size."""
        model = self.model
        self.progress(f"{network_label(self.scene)}: "
                      f"{len(model.net.segments)} segments, {len(model.net.attachment)} "
                      f"attachment nodes, {model.forms.V.dofmap.index_map.size_global * 3} dofs")

    def probes(self, records: list) -> list[dict]:
        """Probe stiffness (experiment/probe.py) of the states of probe.at, in the order
        virgin, contracted, recovered; computed anew at every invocation (two solves each)."""
        strain, at = self.scene.probe.strain, self.scene.probe.at
        out = []
        if "virgin" in at:
            virgin = self.virgin_state()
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

    def virgin_state(self) -> dict:
        """The arrays of the undeformed matrix (w = 0, no internal variables)."""
        return {"w": np.zeros_like(self.cont.x.array)}

    def contract(self) -> dict:
        """Phase 1: the contraction from the reference through every level."""
        return self.branch("contraction", "contraction", None,
                           {"w": np.zeros_like(self.cont.x.array)}, 0.0,
                           marks(0.0, self.levels[-1], self.scene.load.record_every,
                                  self.levels))

    def recover(self, level: float, contraction: dict) -> dict:
        """Phase 2: the recovery to eps_r = 0 from the contraction's state at `level`."""
        at = [s for s in contraction["states"] if abs(s["eps_r"] - level) < MARK_TOL]
        name = f"recovery_{level:.{LEVEL_DECIMALS}f}"
        if not at:
            return BranchRecord(name, "recovery", level, "not_started", error={
                "message": f"contraction did not reach {level}"}).to_dict()
        return self.branch(name, "recovery", level, self.store.load_state(at[-1]), level,
                           marks(level, 0.0, self.scene.load.record_every))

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


def _branches_on_ranks(prog: NetworkProgram, comm, say) -> list | None:
    """The contraction (rank 0) and the recoveries as tasks over the ranks of `comm`; a
    recovery is ready when the contraction has passed its level, and a free rank takes the
    ready one expected longest first (its level: measured 0.3-18.5 s for 4-60% on the paper
    scene; a finished one is reused at no cost). Returns, on rank 0, the recoveries each
    other rank computed. Collective."""
    from fenics_fiber.experiment.tasks import SharedInts, Task, longest_first, run_when_ready
    levels, rank = prog.levels, comm.rank
    ended = len(levels) + 1
    passed = SharedInts(comm, 1)        # levels the contraction has passed; `ended` at its end
    contraction = Task("contraction", levels[-1])   # (the expected cost, as a recovery's)
    tasks = [Task(f"recovery_{lv:.{LEVEL_DECIMALS}f}", lv) for lv in levels]
    index = {t.name: i for i, t in enumerate(tasks)}
    record = {}

    def mark(rec: dict):
        """After a contraction mark's record is written: the levels at or below that mark
        (every level is a mark) have their start states on disk."""
        if rec["name"] == "contraction":
            load = rec["marks_done"][-1]["load"]
            passed.add(0, sum(lv <= load + MARK_TOL for lv in levels) - passed.get(0))

    def ready(task: Task) -> bool:
        if task is contraction:
            return rank == 0
        return passed.get(0) > index[task.name]

    def work(task: Task):
        if task is contraction:
            prog.announce()
            say(f"  the recoveries as tasks on {comm.size} ranks, each from when the "
                "contraction passes its level")
            prog.on_mark = mark
            try:
                record["contraction"] = prog.contract()
            finally:
                prog.on_mark = None
                passed.add(0, ended - passed.get(0))
            return None
        start = record.get("contraction") or read_json(
            prog.out / "branches" / "contraction.json", "branch record")
        return prog.recover(levels[index[task.name]], start)

    try:
        done = run_when_ready(comm, [contraction] + longest_first(tasks), ready, work,
                              lambda line: say(f"  {line}"))
    finally:
        passed.free()
    return comm.gather([t.name for t, _ in done if t is not contraction] if rank else [],
                       root=0)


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


def run(scene: Scene, out: Path, comm=MPI.COMM_WORLD, progress=print,
        step_progress=None) -> dict | None:
    """Contraction through all levels, then recovery from each; returns the results document
    (on rank 0 of `comm`; None on the others). Each rank solves whole branches on its own
    (a model per rank, on MPI.COMM_SELF): on several ranks the recoveries are tasks that free
    ranks take, longest first, and rank 0 then assembles the run from the branch records, as
    a resumed run reuses them (the same numbers as one rank, bitwise on one machine).

    progress(line) reports each branch; step_progress(line), if given, each accepted state."""
    if comm.size == 1:
        return NetworkProgram(scene, out, comm, progress, step_progress).run()
    return _run_on_ranks(scene, Path(out), comm, progress, step_progress)


def parallel_branches(scene: Scene) -> bool:
    """Whether the program's branches can be spread over ranks: the contraction through
    every level, then independent recoveries (the static path, inclusions together)."""
    load = scene.load
    return (scene.solver.path == "static" and load.recovery
            and load.program == "contraction_recovery"
            and (load.contract_order, load.recover_order) == ("together", "together"))


def _run_on_ranks(scene: Scene, out: Path, comm, progress, step_progress) -> dict | None:
    """Rank 0 claims DIR and contracts while the other ranks take recoveries, each as soon as
    the contraction has passed its level (its start state is then on disk: the branch record
    is written at every load mark); rank 0 joins them when the contraction ends. Then rank 0
    runs the program again, which reuses every branch, for the document."""
    rank = comm.rank
    say = progress if rank == 0 else (lambda line: progress(f"[rank {rank}] {line.strip()}"))
    prog = NetworkProgram(scene, out, MPI.COMM_SELF, say, step_progress if rank == 0 else None,
                          writer=rank == 0)
    parallel = parallel_branches(scene)
    if parallel:
        computed = _branches_on_ranks(prog, comm, say)
    wait_for_all(comm)
    if rank != 0:
        return None
    if parallel:                         # the document from the records: every branch reused
        prog.progress = lambda line: None
    doc = prog.run()
    if parallel:                        # the recoveries the other ranks computed
        inv = prog.store.invocation
        others = [name for names in computed for name in names]
        inv["computed"] += others
        inv["reused"] = [n for n in inv["reused"] if n not in inv["computed"]]
        prog.store.finish(doc["timing"]["total"])
    return doc
