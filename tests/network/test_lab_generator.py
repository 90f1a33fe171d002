"""The lab generator rule by rule on hand-made cases (its statistics against the lab's own runs
are measured by benchmarks/lab_generator.py, not asserted: 5 lab seeds give no range a
faithful implementation's 8 seeds must fall inside)."""
from dataclasses import replace

import numpy as np
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.network.cut import scene_network
from fenics_fiber.network.lab import initial, lab_network, lengths
from fenics_fiber.network.lab.branch import _shape
from fenics_fiber.network.lab.rules import LAB, MAX_REDRAWS
from fenics_fiber.network.lab.state import LabState


class Draws:
    """A stand-in for numpy's Generator that returns given numbers, then zeros."""

    def __init__(self, integers=(), uniforms=()):
        self.ints, self.us = list(integers), list(uniforms)

    def integers(self, lo, hi, size):
        out = (self.ints + [0] * size)[:size]
        self.ints = self.ints[size:]
        return np.array(out)

    def random(self, size=None):
        n = 1 if size is None else int(np.prod(size))
        out, self.us = (self.us + [0.0] * n)[:n], self.us[n:]
        return out[0] if size is None else np.array(out).reshape(size)


def small(seed=1001, size=8.0):
    return load_scene(SCENES / "paper.toml", ["network.generator='lab'",
                                              f"network.lab_size={size}", f"network.seed={seed}",
                                              "network.domain_size=8"])


def test_placement_edge_nodes_first_one_edge_after_another():
    X, n_edge = initial.place(np.random.default_rng(0), 25.0)
    assert len(X) == 6000 and n_edge == 480                # N = 9.6 x 25^2, 4 x 120
    assert np.all(X[:120, 0] == -12.5) and np.all(X[120:240, 0] == 12.5)
    assert np.all(X[240:360, 1] == -12.5) and np.all(X[360:480, 1] == 12.5)
    assert np.all(np.abs(X) <= 12.5)


def test_target_valencies_from_one_uniform():
    u = [0.0, 0.79, 0.8, 0.89, 0.9, 0.969, 0.97, 0.999]
    got = initial.target_valencies(Draws(uniforms=u), len(u))
    assert got.tolist() == [3, 3, 4, 4, 5, 5, 6, 6]


def test_linking_redraws_full_nodes_then_links_to_the_last_drawn():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])     # node 2's nearest: 1, then 0
    fibers, forced = initial.link(X, np.array([1, 1, 1]), 200, Draws(), LAB)
    assert fibers == [(0, 1), (2, 1)] and forced == 1      # 0 and 1 full: 2 links to 1 anyway
    assert MAX_REDRAWS == 2001


def test_linking_does_not_check_for_an_existing_link_unless_told():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    targets = np.array([2, 3, 3])
    fibers, _ = initial.link(X, targets, 200, Draws([0, 0]), LAB)
    assert fibers[:2] == [(0, 1), (0, 1)]                  # node 0 drew node 1 twice
    fibers, _ = initial.link(X, targets, 200, Draws([0, 0, 1]),
                             replace(LAB, link_without_check=False))
    assert fibers[:2] == [(0, 1), (0, 2)]


def test_clean_up_drops_both_orientations_of_a_pair_and_repeats_after_the_first():
    made = [(0, 1), (1, 2), (0, 1), (2, 1), (3, 3), (2, 3)]
    assert initial.clean(made, LAB) == [(0, 1), (2, 3)]
    assert initial.clean(made, replace(LAB, reverse_pairs_dropped=False)) == \
        [(0, 1), (1, 2), (2, 3)]


def test_degree_repair_links_to_the_nearest_whether_linked_or_not():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0], [2.5, 3.0]])
    fibers = [(0, 1), (1, 2), (2, 3), (1, 3)]               # degrees 1, 3, 2, 2
    assert initial.repair(X, fibers, LAB) == [(0, 1), (0, 2), (2, 1), (3, 2)]
    assert initial.repair(X, fibers, replace(LAB, repair_duplicates=False)) == \
        [(0, 2), (0, 3), (2, 0), (3, 0)]


def swap_case():
    """Node 0's worst row (0, 1) and candidate 2's row (3, 2), stored in that order: the
    stored-order rewiring (0, 2), (1, 3) makes two fibers of length l_fiber; the textbook one,
    (0, 3), (1, 2), would raise the energy."""
    X = np.array([[0.0, 0.0], [1.0, 0.0], [0.1, 0.0], [1.1, 0.0]])
    return LabState(X, [(0, 1), (3, 2)], 0, 4.0)


def test_a_swap_rewires_by_the_stored_end_order_and_leaves_the_partner_row_stale():
    s = swap_case()
    assert lengths._swap_pass(s, 0.0, [True] * 4, None, LAB) == 1
    assert (s.a, s.b) == ([0, 1], [2, 3])
    assert np.isclose(s.stored_len[0], 0.1) and s.stored_len[1] == 1.0   # row 1 not refreshed
    assert s.stale_rows() == 1 and s.rows == [[0], [1], [0], [1]]
    s = swap_case()
    assert lengths._swap_pass(s, 0.0, [True] * 4, None, replace(LAB, stale_partner=False)) == 1
    assert s.stale_rows() == 0
    s = swap_case()
    assert lengths._swap_pass(s, 0.0, [True] * 4, None,
                              replace(LAB, stored_end_order=False)) == 0
    s = swap_case()
    assert lengths._swap_pass(s, 2.0, [True] * 4, None, LAB) == 0   # under the threshold


def test_move_passes_keep_edge_nodes_and_the_stored_lengths_true():
    rng = np.random.default_rng(2)
    X, n_edge = initial.place(rng, 6.0)
    made, _ = initial.link(X, initial.target_valencies(rng, len(X)), 200, rng, LAB)
    kept = initial.clean(made, LAB)
    s = LabState(X, kept + initial.repair(X, kept, LAB), n_edge, 6.0)
    before = sum(s.stored_en)
    moved, uphill = lengths._move_pass(s, 1.0, 15 * (s.n - n_edge), 0, [False] * s.n, rng, LAB)
    assert 0 < uphill < moved <= s.n - n_edge
    assert np.array_equal(s.positions()[:n_edge], X[:n_edge])
    assert s.stale_rows() == 0 and sum(s.stored_en) < before


def test_branch_energy_by_hand():
    assert _shape([(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0)]) == (1.0, 0, 1, 0)
    assert _shape([(1.0, 0.0), (0.0, 1.0)]) == (8.0, 0, 1, 0)
    e, a, b, straight = _shape([(1.0, 0.0), (-1.0, 0.0), (0.6, 0.8), (0.6, -0.8)])
    assert np.isclose(e, 2 - 1.2) and (a, b, straight) == (0, 1, 0)


def test_a_lab_network_reports_its_stages_and_is_seeded():
    a, b = scene_network(small()), scene_network(small())
    assert np.array_equal(a.nodes, b.nodes) and np.array_equal(a.segments, b.segments)
    st = a.report["lab_stages"]
    assert list(st) == ["init", "round1", "round2", "round3", "round4", "round5", "branch"]
    assert len({v["fibers"] for v in st.values()}) == 1              # swaps keep the count
    assert np.isclose(st["round1"]["swap_skip_threshold"],
                      3 * (st["init"]["median"] - 0.1) ** 2, rtol=1e-12)
    assert st["init"]["nodes_outside_square"] == 0
    assert st["round5"]["stale_stored_rows"] > 0
    assert sum(st[f"round{j}"]["swap_passes"] for j in range(1, 6)) > 0
    assert a.report["generator"] == "lab" and len(a.attachment) > 0
    c = lab_network(small(seed=1002).network)
    assert not np.array_equal(a.nodes[:10], c.nodes[:10])
