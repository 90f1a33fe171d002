"""Hard cases on a small network (10 L_f): each ends certified, or stops with a clear error
naming the load level — never NaN, never an unconverged state reported as done."""
import math

import numpy as np
import pytest
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.experiment import network_program as network_run

pytestmark = pytest.mark.network

SMALL = ["network.domain_size=10", "output.xdmf=false"]


def run(tmp_path, *sets):
    s = load_scene(SCENES / "paper.toml", SMALL + list(sets))
    return network_run.run(s, tmp_path, progress=lambda *a: None)


def check(r):
    for s in r["states"]:
        assert all(math.isfinite(s[k]) for k in ("energy", "residual", "max_displacement"))
    for b in r["branches"]:
        if b["status"] == "failed":
            assert "load" in b["error"]["message"]          # names the level it could not pass
    done = [s for s in r["states"] if s["how"] != "initial"]
    assert all(s["certified"] for s in done), "an uncertified state was reported"


@pytest.mark.parametrize("sets", [
    ["load.levels=[0.6]", "load.record_every=1.0", "solver.max_step=1.0"],   # one huge step
    ["load.levels=[0.6]", "network.elements_per_segment=1"],                 # coarsest
    ["load.levels=[0.4]", "material.EI=1e-6"],                               # very slender
    ["load.levels=[0.4]", "material.EI=1e-2"],                               # stubby
    ["load.levels=[0.4]", "inclusion.model=compliant", "inclusion.stiffness_ratio=1e8"],
], ids=["one-step-to-60%", "one-element-per-fiber", "slender-1e-6", "stubby-1e-2",
        "compliant-1e8"])
def test_hard_case_is_certified_or_stops_clearly(tmp_path, sets):
    r = run(tmp_path, "network.seed=3", *sets)
    check(r)
    assert all(x["status"] == "complete" for x in r["recoveries"])
    for x in r["recoveries"]:
        assert x["final"]["energy"] < 1e-20 and x["final"]["negative_eigenvalues"] == 0


@pytest.mark.parametrize("seed", [1, 2, 4])
@pytest.mark.parametrize("settings", [[], ["network.elements_per_segment=1",
                                           "solver.max_step=1.0", "load.record_every=0.3"]],
                         ids=["default", "coarsest"])
@pytest.mark.slow
def test_sixty_percent_and_full_recovery(tmp_path, seed, settings):
    r = run(tmp_path, f"network.seed={seed}", "load.levels=[0.6]", *settings)
    check(r)
    rec = r["recoveries"][0]
    assert rec["status"] == "complete"
    assert rec["final"]["negative_eigenvalues"] == 0 and not rec["final"]["flagged"]


def _hand_network(tmp_path, name, edit):
    """A generated 10 L_f network (seed 3, before the inclusion cut), edited, saved as a file."""
    from fenics_fiber import network
    from fenics_fiber.network.files import save_network
    p = load_scene(SCENES / "paper.toml", SMALL + ["network.seed=3"]).network
    net = network.generate(p)
    nodes, segs = edit(net.nodes.copy(), net.segments.copy(), np.random.default_rng(0))
    path = tmp_path / f"{name}.geom.json"
    save_network(network.Network(nodes, segs, domain_size=net.domain_size), path)
    return path


def _split(nodes, segs, k, at):
    """Split segment k at the point a fraction `at` from its first end (a new degree-2 node)."""
    a, b = segs[k]
    nodes = np.vstack([nodes, nodes[a] + at * (nodes[b] - nodes[a])])
    m = len(nodes) - 1
    segs = np.vstack([np.delete(segs, k, axis=0), [[a, m], [m, b]]])
    return nodes, segs


def short_segments_and_near_coincident_nodes(nodes, segs, rng):
    """20 segments split 0.05 L_f (the minimum) from one end, and 10 pairs of unconnected
    nodes on different fibers 1e-3 L_f apart."""
    lengths = np.hypot(*(nodes[segs[:, 1]] - nodes[segs[:, 0]]).T)
    picks = rng.choice(np.flatnonzero(lengths > 0.5), 30, replace=False)
    pairs = [tuple(segs[k]) for k in picks]
    for a, b in pairs[:20]:
        k = int(np.flatnonzero((segs[:, 0] == a) & (segs[:, 1] == b))[0])
        nodes, segs = _split(nodes, segs, k, 0.05 / np.hypot(*(nodes[b] - nodes[a])))
    from scipy.spatial import cKDTree
    for a, b in pairs[20:]:
        k = int(np.flatnonzero((segs[:, 0] == a) & (segs[:, 1] == b))[0])
        nodes, segs = _split(nodes, segs, k, 0.5)
        m = len(nodes) - 1
        # the nearest other segment's closest point, moved to 1e-3 from m, becomes a node
        mids = 0.5 * (nodes[segs[:, 0]] + nodes[segs[:, 1]])
        order = cKDTree(mids).query(nodes[m], k=8)[1]
        j = next(int(j) for j in order if m not in segs[j])
        nodes, segs = _split(nodes, segs, j, 0.5)
        nodes[-1] = nodes[m] + 1e-3 * np.array([np.cos(0.3), np.sin(0.3)])
    return nodes, segs


def near_connectivity_threshold(nodes, segs, rng):
    """Delete 30% of the segments at random: dangling chains and clusters hanging by one
    joint (the inclusion cut then drops clusters that lost every attachment)."""
    keep = rng.random(len(segs)) > 0.30
    return nodes, segs[keep]


@pytest.mark.parametrize("edit", [short_segments_and_near_coincident_nodes,
                                  near_connectivity_threshold], ids=lambda f: f.__name__)
def test_hand_built_network_to_sixty_percent(tmp_path, edit):
    import networkx as nx
    path = _hand_network(tmp_path, edit.__name__, edit)
    r = run(tmp_path, f"network.file={str(path)!r}", "load.levels=[0.6]")
    net = r["effects"]["network"]
    if edit is near_connectivity_threshold:
        # the unedited network: mean degree 3.08, 9 free ends, 9 bridges
        assert net["mean_degree_all_nodes"] < 2.6
        assert net["degree_histogram"]["1"] >= 25             # dangling chain ends
        from fenics_fiber.network.files import load_network
        g = nx.Graph(load_network(tmp_path / "network.geom.json").segments.tolist())
        assert len(list(nx.bridges(g))) > 30                  # many single-joint hangings
    else:
        from scipy.spatial import cKDTree
        assert net["segment_length"]["min"] == pytest.approx(0.05, abs=1e-9)
        from fenics_fiber.network.files import load_network
        cut = load_network(tmp_path / "network.geom.json")
        d, _ = cKDTree(cut.nodes).query(cut.nodes, k=2)
        assert (d[:, 1] < 2e-3).sum() >= 10                   # near-coincident pairs kept
    check(r)
    rec = r["recoveries"][0]
    assert rec["status"] == "complete", rec["error"]
    assert rec["final"]["negative_eigenvalues"] == 0 and not rec["final"]["flagged"]


@pytest.mark.slow
def test_fold_on_the_finest_mesh_is_passed(tmp_path):
    """Seed 1 of the paper's 23 L_f network with 8 elements per segment meets a fold at
    eps_r = 0.0798 (lowest eigenvalue 1.6e-10). There the proximal iteration creeps: its
    moves shrink by 2.5% per iteration. And undamped Newton, started at the equilibrium,
    fails its increment test on round-off. Before the Aitken step and the round-off
    acceptance, this run stopped at 0.0798. ~100 s."""
    s = load_scene(SCENES / "paper.toml", ["network.elements_per_segment=8",
                                           "output.xdmf=false", "load.levels=[0.12]",
                                           "load.recovery=false"])
    r = network_run.run(s, tmp_path, progress=lambda *a: None)
    check(r)
    assert r["error"] is None
    assert r["states"][-1]["eps_r"] == pytest.approx(0.12)
    assert not r["states"][-1]["flagged"]
