"""Tasks over MPI ranks, dynamically: every rank takes the next task from one shared list as
soon as it is free, the longest expected first (greedy list scheduling, LPT order).

The list is ordered once, the same on every rank; a flag per task in an MPI window on rank 0,
set with an atomic fetch-and-add, says who took it, so no rank is a dedicated master and a
rank that is busy in a solve delays no other. A task may wait for others (run_when_ready:
a rank takes the first untaken task that is ready on it). The policy itself (`longest_first`,
`simulate`; for task graphs `bottom_levels`, `simulate_graph`) needs no MPI and no dolfinx.
"""
from __future__ import annotations

import heapq
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np


@dataclass(frozen=True)
class Task:
    """One unit of work: `name` identifies it (a branch name), `cost` is its expected wall
    time in any consistent unit (only the order matters to the policy)."""
    name: str
    cost: float


def longest_first(tasks: Sequence[Task]) -> list[Task]:
    """The order in which free ranks take tasks: longest expected first, ties by name (the
    same order on every rank)."""
    return sorted(tasks, key=lambda t: (-t.cost, t.name))


def simulate(durations: Sequence[float], ranks: int) -> dict:
    """The makespan of greedy list scheduling (each free rank takes the next task of
    `durations`, in that order) on `ranks` ranks, with the lower bound
    max(total / ranks, longest task) and the efficiency total / (ranks * makespan)."""
    free = [0.0] * ranks
    heapq.heapify(free)
    for d in durations:
        heapq.heappush(free, heapq.heappop(free) + d)
    makespan = max(free) if durations else 0.0
    total = float(sum(durations))
    bound = max(total / ranks, max(durations, default=0.0))
    return {"ranks": ranks, "makespan": makespan, "lower_bound": bound,
            "efficiency": total / (ranks * makespan) if makespan > 0 else 1.0}


def bottom_levels(costs: dict, after: dict) -> dict:
    """Each task's bottom level: its cost plus the longest chain of tasks that need it
    (after[name] = the tasks `name` needs first). The critical path of the graph is the
    largest bottom level."""
    needed_by = {name: [] for name in costs}
    for name, needs in after.items():
        for need in needs:
            needed_by[need].append(name)
    level = {}

    def of(name):
        if name not in level:
            level[name] = costs[name] + max((of(n) for n in needed_by[name]), default=0.0)
        return level[name]
    for name in costs:
        of(name)
    return level


def simulate_graph(costs: dict, after: dict, ranks: int) -> dict:
    """Greedy list scheduling of a task graph on `ranks` ranks: whenever a rank is free it
    takes the ready task (every task it needs finished) of the largest bottom level, ties
    by name; with no edges that is longest first. Returns the makespan, the lower bound
    max(total / ranks, critical path) and the efficiency total / (ranks * makespan)."""
    level = bottom_levels(costs, after)
    waiting = {name: set(after.get(name, ())) for name in costs}
    needed_by = {name: [n for n in costs if name in waiting[n]] for name in costs}
    ready = [(-level[n], n) for n, w in waiting.items() if not w]
    heapq.heapify(ready)
    running, free, now = [], ranks, 0.0        # running: (finish time, name)
    while ready or running:
        while free and ready:
            _, name = heapq.heappop(ready)
            heapq.heappush(running, (now + costs[name], name))
            free -= 1
        now, name = heapq.heappop(running)
        free += 1
        for n in needed_by[name]:
            waiting[n].discard(name)
            if not waiting[n]:
                heapq.heappush(ready, (-level[n], n))
    total = float(sum(costs.values()))
    critical = max(level.values(), default=0.0)
    bound = max(total / ranks, critical)
    return {"ranks": ranks, "makespan": now, "lower_bound": bound, "critical_path": critical,
            "efficiency": total / (ranks * now) if now > 0 else 1.0}


class SharedInts:
    """n integers that all ranks of `comm` read and add to atomically (MPI one-sided
    operations on a window held by rank 0), all 0 at first; collective to create and to
    free."""

    def __init__(self, comm, n: int = 1):
        from mpi4py import MPI
        self._MPI = MPI
        size = np.dtype("i8").itemsize
        self.win = MPI.Win.Allocate(n * size if comm.rank == 0 else 0, size, comm=comm)
        if comm.rank == 0:
            np.frombuffer(self.win.tomemory(), dtype="i8")[:] = 0
        comm.Barrier()

    def add(self, i: int, value: int = 1) -> int:
        """Add `value` to integer i; returns its value before."""
        one, old = np.array([value], dtype="i8"), np.zeros(1, dtype="i8")
        self.win.Lock(0, self._MPI.LOCK_EXCLUSIVE)
        self.win.Fetch_and_op(one, old, 0, i, self._MPI.SUM)
        self.win.Unlock(0)
        return int(old[0])

    def get(self, i: int) -> int:
        """Integer i's current value."""
        return self.add(i, 0)

    def free(self):
        """Release the window (collective)."""
        self.win.Free()


def run_tasks(comm, tasks: Sequence[Task], work: Callable[[Task], object],
              on_done: Callable[[str], None] | None = None) -> list:
    """Run `work(task)` for every task, each on whichever rank of `comm` is free first, in
    longest-first order; returns the (task, result) pairs this rank ran (on_done: as
    run_in_order). Collective."""
    return run_in_order(comm, longest_first(tasks), work, on_done)


POLL_S = 0.05          # how often a rank with no ready task looks again [s]


def wait_for_all(comm):
    """A barrier that sleeps while it waits, looking every POLL_S: MPI's own barrier (and
    every blocking collective) spins a core while it waits, so a rank done early would keep
    its core from the others on a shared machine; Python's signal handlers run meanwhile."""
    request = comm.Ibarrier()
    while not request.Test():
        time.sleep(POLL_S)


def run_when_ready(comm, order: Sequence[Task], ready: Callable[[Task], bool],
                   work: Callable[[Task], object],
                   on_done: Callable[[str], None] | None = None) -> list:
    """Run `work(task)` for every task of `order` (the same list on every rank of `comm`): a
    free rank takes the first task that no rank has taken and for which ready(task) holds on
    it (e.g. the state it starts from exists), and looks again every POLL_S while none is
    ready. A task is taken by an atomic fetch-and-add on its own flag. Returns the (task,
    result) pairs this rank ran; on_done(line) after each: how many of all are done and the
    time left, estimated from the expected costs of those done and left. Collective."""
    n = len(order)
    shared = SharedInts(comm, n + 2)    # a flag per task, then tasks done, cost done [ms]
    mine, t0, total = [], time.perf_counter(), sum(t.cost for t in order)
    taken = set()                       # tasks this rank knows to be taken
    try:
        while len(taken) < n:
            pick, waiting = None, False
            for i, task in enumerate(order):
                if i in taken or shared.get(i):
                    taken.add(i)
                elif not ready(task):
                    waiting = True
                else:
                    taken.add(i)
                    if shared.add(i) == 0:
                        pick = task
                        break
            if pick is None:
                if waiting:
                    time.sleep(POLL_S)
                continue
            mine.append((pick, work(pick)))
            done = shared.add(n) + 1
            cost_done = shared.add(n + 1, round(1000 * pick.cost)) / 1000 + pick.cost
            if on_done is not None:
                left = (time.perf_counter() - t0) * (total - cost_done) / max(cost_done, 1e-9)
                on_done(f"{done}/{n} tasks done, about {left:.0f} s left")
    finally:
        wait_for_all(comm)              # the window's release waits for every rank: asleep
        shared.free()
    return mine


def run_in_order(comm, order: Sequence[Task], work: Callable[[Task], object],
                 on_done: Callable[[str], None] | None = None) -> list:
    """Run `work(task)` for every task, each on whichever rank of `comm` is free first, in
    the given order (the same on every rank); returns the (task, result) pairs this rank
    ran. on_done(line), after each task this rank ran: how many of all are done and the
    time left, estimated from the expected costs of those done and left. Collective."""
    return run_when_ready(comm, order, lambda task: True, work, on_done)
