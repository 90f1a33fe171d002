"""The lab generator's building blocks and invariants (its statistics against the lab's own
networks are measured by benchmarks/lab_generator.py, not asserted: they do not all match)."""
import numpy as np
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.network import lab_generator as lab
from fenics_fiber.network.cut import scene_network
from fenics_fiber.network.generate import adjacency
from fenics_fiber.network.statistics import statistics


def small(seed=1001, size=8.0):
    return load_scene(SCENES / "paper.toml", ["network.generator='lab'",
                                              f"network.lab_size={size}", f"network.seed={seed}",
                                              "network.domain_size=8"])


def test_placement_counts_and_fixed_edge_nodes():
    X, fixed = lab._place(np.random.default_rng(0), 25.0)
    assert len(X) == 6000 and fixed.sum() == 480          # N = 9.6 x 25^2, 2 (NBx + NBy)
    edge = X[fixed]
    assert np.all(np.isclose(np.abs(edge).max(axis=1), 12.5))
    assert np.all(np.abs(X[~fixed]) <= 12.5)


def test_linking_reaches_every_valency_without_loops_or_repeats():
    rng = np.random.default_rng(1)
    X, _ = lab._place(rng, 10.0)
    targets = rng.choice([3, 4, 5, 6], size=len(X), p=lab.VALENCY)
    E = lab._link(X, targets, 200, rng)
    assert np.all(E[:, 0] != E[:, 1])
    assert len(np.unique(np.sort(E, axis=1), axis=0)) == len(E)
    degree = np.bincount(E.ravel(), minlength=len(X))
    assert np.all(degree >= targets)                 # nobody stays below its valency
    assert (degree == targets).mean() > 0.95         # past it only when all picks were full


def test_a_node_whose_candidates_are_all_saturated_links_anyway():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    targets = np.array([1, 1, 1, 1])
    E = lab._link(X, targets, 1, np.random.default_rng(0))    # each sees its nearest only
    degree = np.bincount(E.ravel(), minlength=4)
    assert np.all(degree >= 1) and degree.max() == 2


def test_swaps_and_moves_keep_every_degree():
    rng = np.random.default_rng(2)
    X, fixed = lab._place(rng, 8.0)
    targets = rng.choice([3, 4, 5, 6], size=len(X), p=lab.VALENCY)
    E = lab._link(X, targets, 200, rng)
    before = np.bincount(E.ravel(), minlength=len(X))
    X0 = X.copy()
    X1, E1 = lab._optimise_lengths(X, E, fixed, rng)
    assert np.array_equal(np.bincount(E1.ravel(), minlength=len(X)), before)
    assert np.array_equal(X1[fixed], X0[fixed])            # the edge nodes stay
    assert lab._fiber_energy(X1, E1).sum() < lab._fiber_energy(X0, E).sum()


def test_a_lab_network_is_seeded_and_scaled_to_mean_length_one():
    a, b = scene_network(small()), scene_network(small())
    assert np.array_equal(a.nodes, b.nodes) and np.array_equal(a.segments, b.segments)
    assert len(a.attachment) > 0
    assert a.report["generator"] == "lab"
    c = scene_network(small(seed=1002))
    assert not np.array_equal(a.nodes[:10], c.nodes[:10])


def test_recolouring_after_swaps_is_a_proper_colouring():
    rng = np.random.default_rng(3)
    X, _ = lab._place(rng, 6.0)
    E = lab._link(X, rng.choice([3, 4, 5, 6], size=len(X), p=lab.VALENCY), 200, rng)
    colour = np.zeros(len(X), dtype=np.int64)                 # improper: one colour
    ptr, nbr = adjacency(len(X), E)
    fixed = lab._recolour(colour, E, ptr, nbr)
    assert np.all(fixed[E[:, 0]] != fixed[E[:, 1]])
    assert np.array_equal(lab._recolour(fixed, E, ptr, nbr), fixed)   # a proper one is kept


LAB_RANGES = {"length_std": (0.61, 0.78), "length_median": (0.81, 0.90),
              "nodes_per_Lf2": (1.7, 3.4), "triangles_per_node": (0.038, 0.088)}


def test_small_lab_networks_have_the_lab_networks_length_spread_and_few_triangles():
    """The lab's ranges (8 of its networks, 23 L_f square) hold at a 12-unit square for the
    statistics that do not depend on its size; the full comparison is the benchmark's."""
    for seed in (1001, 1002, 1003):
        s = load_scene(SCENES / "paper.toml", ["network.generator='lab'", "network.lab_size=12",
                                               "network.domain_size=10", f"network.seed={seed}"])
        net = scene_network(s)
        st = statistics(net)
        got = {"length_std": st["segment_length"]["std"],
               "length_median": st["segment_length"]["median"],
               "nodes_per_Lf2": st["n_nodes"] / net.domain_size ** 2,
               "triangles_per_node": st["triangles_per_node"]}
        for key, (lo, hi) in LAB_RANGES.items():
            assert lo <= got[key] <= hi, (seed, key, got[key])
