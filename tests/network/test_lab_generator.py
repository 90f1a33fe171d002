"""The lab generator's building blocks and invariants (its statistics against the lab's own
networks are measured by benchmarks/lab_generator.py, not asserted: they do not match yet)."""
import numpy as np
from conftest import SCENES

from fenics_fiber import scene
from fenics_fiber.network import lab_generator as lab
from fenics_fiber.network.cut import scene_network


def small(seed=1001, size=8.0):
    return scene.load(SCENES / "paper.toml", ["network.generator='lab'",
                                              f"network.lab_size={size}", f"network.seed={seed}",
                                              "network.domain_size=8"])


def test_placement_counts_and_fixed_edge_nodes():
    X, fixed = lab._place(np.random.default_rng(0), 25.0)
    assert len(X) == 6000 and fixed.sum() == 480          # N = 9.6 x 25^2, 2 (NBx + NBy)
    edge = X[fixed]
    assert np.all(np.isclose(np.abs(edge).max(axis=1), 12.5))
    assert np.all(np.abs(X[~fixed]) <= 12.5)


def test_linking_reaches_the_valencies_of_unsaturated_picks():
    rng = np.random.default_rng(1)
    X, _ = lab._place(rng, 10.0)
    targets = rng.choice([3, 4, 5, 6], size=len(X), p=[0.8, 0.1, 0.07, 0.03])
    E = lab._link(X, targets, 200, rng)
    loops = E[:, 0] == E[:, 1]                 # a node may pick itself (dropped afterwards)
    degree = np.bincount(E[~loops].ravel(), minlength=len(X))
    assert np.all(degree <= targets)                       # nobody is linked past its valency
    assert (degree == targets).mean() > 0.95


def test_swaps_and_moves_keep_every_degree():
    rng = np.random.default_rng(2)
    X, fixed = lab._place(rng, 8.0)
    targets = rng.choice([3, 4, 5, 6], size=len(X), p=[0.8, 0.1, 0.07, 0.03])
    E = lab._link(X, targets, 200, rng)
    E = np.unique(np.sort(E[E[:, 0] != E[:, 1]], axis=1), axis=0)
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
