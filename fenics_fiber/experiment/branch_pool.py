"""Many networks' branches as one pool of tasks on MPI ranks: the seeds of a study or a sweep.

For networks whose program is a contraction through every level and then independent
recoveries (network_program.parallel_branches), every contraction is a task and every
recovery a task that needs its network's contraction. The tasks go out in one order, the same
on every rank (tasks.run_in_order): the contractions first, then the recoveries, each group
longest expected first (a branch's earlier wall time, else an estimate from the run's
expected time shared by load marks). A rank that takes a recovery whose contraction still
runs elsewhere waits for it (one flag per network in a shared window). A rank builds a
network's model once, when it first takes one of its tasks (on COMM_SELF).

When every task is done, each network is finished by the rank that contracted it: its program
runs again, reusing every branch, and results.json is written, with the branches the other
ranks computed listed in its invocation. Then every network's metrics.json (computed from its
files alone, seconds each) is a task of a second pool, the most saved states first. Every
state is the one-rank
run's (bitwise on one machine): a branch depends only on its start state and the scene.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from mpi4py import MPI

from fenics_fiber.experiment.budget import expected_seconds, load_marks
from fenics_fiber.experiment.network_program import NetworkProgram
from fenics_fiber.experiment.run_recipe import write_outputs
from fenics_fiber.experiment.tasks import SharedInts, Task, longest_first, run_in_order
from fenics_fiber.io.files import DamagedFile, read_json
from fenics_fiber.scene_schema import LEVEL_DECIMALS
from fenics_fiber.typed_scene import Scene

POLL_S = 0.05                           # how often a waiting rank looks at a flag
CONTRACTING, CONTRACTED, CRASHED = 0, 1, 2   # a network's flag


@dataclass(frozen=True)
class Network:
    """One network of the pool: its scene, its run directory and its progress(line)."""
    scene: Scene
    out: Path
    progress: Callable


def run_networks(nets: list[Network], comm, on_done=None) -> list[tuple[int, dict]]:
    """Solve every network of `nets`, its branches as tasks over the ranks of `comm`;
    returns, for the networks this rank finished, (index, {"status", "error"}), status
    "complete" or "failed". on_done(line): the pool's progress after each task this rank
    ran (tasks.run_in_order). Collective."""
    pool = _Pool(nets)
    flags = SharedInts(comm, len(nets))
    try:
        run_in_order(comm, pool.order(), lambda task: pool.work(task, flags), on_done)
    finally:
        flags.free()
    mine = {i: pool.report(i) for i in pool.progs if i not in pool.owned}
    everyone = comm.allgather(mine | {i: {"crash": pool.crashes.get(i)} for i in pool.crashes
                                      if i not in mine})
    finished = {i: pool.finish(i, [r[i] for r in everyone if i in r]) for i in pool.owned}
    # the metrics (seconds per network, from the files alone) as tasks of their own
    solved = comm.allgather([i for i, r in finished.items() if "document" in r])
    tasks = [Task(f"{i}/metrics", _expected_metrics(nets[i])) for r in solved for i in r]
    failed = dict(run_in_order(comm, longest_first(tasks), pool.metrics, on_done))
    failed = {k: v for d in comm.allgather({int(t.name.split("/")[0]): e for t, e in
                                            failed.items() if e}) for k, v in d.items()}
    for i, r in finished.items():
        r.pop("document", None)
        if i in failed:
            r.update(status="failed", error=failed[i])
    return list(finished.items())


class _Pool:
    """One rank's side of the pool: its programs (per network), the networks it contracted
    (`owned`), the time its tasks took and what crashed."""

    def __init__(self, nets: list[Network]):
        self.nets = nets
        self.progs, self.owned, self.walls, self.crashes = {}, [], {}, {}
        self.contractions = {}  # network index -> its finished contraction's record
        self.tasks = {}         # task name -> (network index, level or None)

    def order(self) -> list[Task]:
        """Every contraction, then every recovery, each longest expected first."""
        contractions, recoveries = [], []
        for i, net in enumerate(self.nets):
            costs = _expected(net)
            contractions.append(Task(f"{i}/contraction", costs["contraction"]))
            self.tasks[f"{i}/contraction"] = (i, None)
            for level in sorted(net.scene.load.levels):
                name = f"recovery_{level:.{LEVEL_DECIMALS}f}"
                recoveries.append(Task(f"{i}/{name}", costs[name]))
                self.tasks[f"{i}/{name}"] = (i, level)
        return longest_first(contractions) + longest_first(recoveries)

    def work(self, task: Task, flags: SharedInts):
        """Run one task; never raises (a crash is kept for the network's report)."""
        i, level = self.tasks[task.name]
        net, t0 = self.nets[i], time.perf_counter()
        if level is None:
            self.owned.append(i)
            try:
                self.progs[i] = NetworkProgram(net.scene, net.out, MPI.COMM_SELF,
                                               net.progress)
                self.progs[i].announce()
                self.progs[i].contract()
                flag = CONTRACTED
            except Exception:     # noqa: BLE001 - a defect stops this network, not the pool
                self.crashes[i] = traceback.format_exc()
                flag = CRASHED
            flags.add(i, flag)
        else:
            while (flag := flags.get(i)) == CONTRACTING:
                time.sleep(POLL_S)
            if flag == CRASHED:
                return
            try:
                prog = self.progs.get(i)
                if prog is None:
                    prog = self.progs[i] = NetworkProgram(
                        net.scene, net.out, MPI.COMM_SELF, net.progress, writer=False)
                if i not in self.contractions:     # read and verified once per rank
                    self.contractions[i] = self._contraction(prog)
                prog.recover(level, self.contractions[i])
            except Exception:     # noqa: BLE001
                self.crashes[i] = traceback.format_exc()
        self.walls[i] = self.walls.get(i, 0.0) + time.perf_counter() - t0

    @staticmethod
    def _contraction(prog: NetworkProgram) -> dict:
        """The finished contraction's record, as the rank that ran it returned it: a
        complete one as a rerun reuses it, a failed one as written."""
        rec = read_json(prog.out / "branches" / "contraction.json", "branch record")
        if rec["status"] != "complete":
            return rec
        say, prog.progress = prog.progress, lambda line: None
        try:
            return prog.contract()          # reused: nothing is computed
        finally:
            prog.progress = say

    def report(self, i: int) -> dict:
        """What this rank did for network i, for the rank that finishes it."""
        inv = self.progs[i].store.invocation
        return {"computed": inv["computed"], "resumed": inv["resumed"],
                "wall_s": self.walls.get(i, 0.0), "crash": self.crashes.get(i)}

    def finish(self, i: int, others: list[dict]) -> dict:
        """Network i's results.json and metrics.json (this rank contracted it); never raises
        (a failure is the network's report)."""
        try:
            return self._finish(i, others)
        except Exception:     # noqa: BLE001 - a full disk, a defect: this network fails
            crash = traceback.format_exc()
            return {"status": "failed", "error": {
                "message": crash.strip().splitlines()[-1], "traceback": crash}}

    def _finish(self, i: int, others: list[dict]) -> dict:
        net = self.nets[i]
        crash = self.crashes.get(i) or next((r["crash"] for r in others if r.get("crash")),
                                            None)
        if crash is not None:
            last = crash.strip().splitlines()[-1]
            net.progress(f"FAILED: {last}")
            return {"status": "failed", "error": {"message": last, "traceback": crash}}
        prog, t0 = self.progs[i], time.perf_counter()
        say, prog.progress = prog.progress, lambda line: None
        try:
            doc = prog.run()              # every branch reused: the run's document
        finally:
            prog.progress = say
        # this invocation as one rank's: each branch computed, resumed or reused, in order
        inv = prog.store.invocation
        names = [b["name"] for b in doc["branches"] if b["status"] != "not_started"]
        for key in ("computed", "resumed"):
            done = set(inv[key]).union(*(r[key] for r in others))
            inv[key] = [n for n in names if n in done]
        inv["reused"] = [n for n in names if n not in inv["computed"] + inv["resumed"]]
        wall = self.walls.get(i, 0.0) + sum(r["wall_s"] for r in others) + \
            time.perf_counter() - t0
        prog.store.finish(wall)
        write_outputs(net.scene, net.out, doc, wall, metrics=False)
        status = "failed" if doc["error"] else "complete"
        net.progress(f"{status} ({wall:.1f} s of work over the ranks)")
        return {"status": status, "error": doc["error"], "document": True}

    def metrics(self, task: Task) -> dict | None:
        """A network's metrics.json from its files; None, or its error (never raises)."""
        from fenics_fiber.analysis.run_metrics import evaluate_run
        net = self.nets[int(task.name.split("/")[0])]
        try:
            evaluate_run(net.out)
        except Exception:     # noqa: BLE001 - this network fails, the others go on
            crash = traceback.format_exc()
            net.progress(f"FAILED (metrics): {crash.strip().splitlines()[-1]}")
            return {"message": crash.strip().splitlines()[-1], "traceback": crash}
        return None


def _expected_metrics(net: Network) -> float:
    """A network's metrics' expected cost: its number of saved states (what they read)."""
    try:
        return float(len(read_json(net.out / "results.json", "results")["states"]))
    except (DamagedFile, KeyError, TypeError):
        return 1.0


def _expected(net: Network) -> dict:
    """Each branch's expected wall time [s]: its wall time in an earlier record of this
    directory, else the run's expected time (budget.expected_seconds) shared by load marks."""
    per_mark = expected_seconds(net.scene) / load_marks(net.scene)
    load, costs = net.scene.load, {}
    levels = sorted(load.levels)
    marks = {"contraction": levels[-1] / load.record_every + len(levels)}
    for level in levels:
        marks[f"recovery_{level:.{LEVEL_DECIMALS}f}"] = level / load.record_every + 1
    for name, n in marks.items():
        try:
            costs[name] = float(read_json(net.out / "branches" / f"{name}.json",
                                          "branch record")["wall_s"])
        except (DamagedFile, KeyError, TypeError, ValueError):
            costs[name] = per_mark * n
    return costs
