"""The scheduling policy on its own (no dolfinx): longest first, greedy list scheduling's
makespan against hand-computed schedules, the readiness policy on one rank, and a rank that
waits for another asleep (two MPI ranks)."""
import subprocess
import sys

import pytest
from conftest import ENV_BEFORE_MPI, mpirun

from fenics_fiber.experiment.tasks import (
    Task,
    bottom_levels,
    longest_first,
    simulate,
    simulate_graph,
)


def test_longest_first_with_ties_by_name():
    tasks = [Task("b", 1.0), Task("a", 3.0), Task("c", 3.0), Task("d", 0.5)]
    assert [t.name for t in longest_first(tasks)] == ["a", "c", "b", "d"]


@pytest.mark.parametrize("durations, ranks, makespan", [
    ([5, 4, 3, 3, 2], 2, 9),        # 5+3 | 4+3+2: rank 0 takes 5, rank 1 takes 4, ...
    ([5, 4, 3, 3, 2], 3, 6),        # 5 | 4+2 | 3+3
    ([5, 4, 3, 3, 2], 8, 5),        # each its own rank: the longest task
    ([1.0] * 10, 4, 3),             # 3+3+2+2
    ([], 4, 0),
])
def test_greedy_list_scheduling(durations, ranks, makespan):
    r = simulate(durations, ranks)
    assert r["makespan"] == makespan
    total = sum(durations)
    assert r["lower_bound"] == max(total / ranks, max(durations, default=0))
    assert r["makespan"] >= r["lower_bound"]
    assert r["efficiency"] == (total / (ranks * makespan) if makespan else 1.0)


def test_one_rank_takes_the_sum():
    assert simulate([2.0, 3.0, 4.5], 1)["makespan"] == 9.5


def test_bottom_levels_are_the_longest_chains_to_the_end():
    costs = {"c1": 5.0, "r1a": 2.0, "r1b": 7.0, "c2": 1.0, "r2": 3.0}
    after = {"r1a": ["c1"], "r1b": ["c1"], "r2": ["c2"]}
    assert bottom_levels(costs, after) == {"c1": 12.0, "r1a": 2.0, "r1b": 7.0, "c2": 4.0,
                                           "r2": 3.0}


@pytest.mark.parametrize("ranks, makespan", [
    # by hand: the contractions first (c1 has the longer chain), then the ready recoveries
    # by bottom level: rank A c1 0-5, r1b 5-12; rank B c2 0-1, r2 1-4, r1a 5-7
    (2, 12.0),
    (1, 18.0),                  # the sum
    (8, 12.0),                  # the critical path c1 + r1b
])
def test_graph_scheduling_by_hand(ranks, makespan):
    costs = {"c1": 5.0, "r1a": 2.0, "r1b": 7.0, "c2": 1.0, "r2": 3.0}
    after = {"r1a": ["c1"], "r1b": ["c1"], "r2": ["c2"]}
    r = simulate_graph(costs, after, ranks)
    assert r["makespan"] == makespan
    assert r["critical_path"] == 12.0
    assert r["lower_bound"] == max(18.0 / ranks, 12.0)


def test_without_edges_the_graph_schedule_is_longest_first():
    durations = [5, 4, 3, 3, 2, 7, 1]
    costs = {f"t{i}": float(d) for i, d in enumerate(durations)}
    for ranks in (1, 2, 3, 5):
        assert simulate_graph(costs, {}, ranks)["makespan"] == \
            simulate(sorted(durations, reverse=True), ranks)["makespan"]


def test_a_rank_takes_the_first_ready_task_and_waits_while_none_is():
    """run_when_ready on one rank (MPI's COMM_SELF): tasks become ready only as the work
    done so far allows (here: "b" needs "a"; "c" is ready after a poll has gone by), and each
    is taken once, in the given order among those ready."""
    from mpi4py import MPI

    from fenics_fiber.experiment.tasks import run_when_ready
    done, polls = [], []

    def ready(task):
        if task.name == "c":
            polls.append(1)
            return len(polls) > 3              # not ready the first three times it is asked
        return task.name != "b" or "a" in done

    order = [Task("b", 3.0), Task("c", 2.0), Task("a", 1.0)]
    ran = run_when_ready(MPI.COMM_SELF, order, ready, lambda t: done.append(t.name) or t.name)
    assert [t.name for t, _ in ran] == done == ["a", "b", "c"]
    assert len(polls) == 4


WAIT_SCRIPT = """
import sys, time
from mpi4py import MPI
from fenics_fiber.experiment.tasks import wait_for_all
comm = MPI.COMM_WORLD
if comm.rank == 1:
    time.sleep(2.0)                    # the late rank
cpu = time.process_time()
wait_for_all(comm)
if comm.rank == 0:
    print(time.process_time() - cpu)   # what the early rank spent waiting
"""


@pytest.mark.mpi
def test_a_rank_waiting_for_the_others_sleeps(tmp_path):
    """The early rank waits 2 s for the late one; spinning (MPI's own barrier) would cost it
    ~2 s of CPU, asleep it costs almost none."""
    script = tmp_path / "wait.py"
    script.write_text(WAIT_SCRIPT)
    p = subprocess.run(mpirun(2) + [sys.executable, str(script)], capture_output=True,
                       text=True, env=ENV_BEFORE_MPI, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert float(p.stdout.split()[-1]) < 0.5
