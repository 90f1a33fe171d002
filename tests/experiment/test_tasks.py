"""The scheduling policy on its own (no MPI, no dolfinx): longest first, and greedy list
scheduling's makespan against hand-computed schedules."""
import pytest

from fenics_fiber.experiment.tasks import Task, longest_first, simulate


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
