"""Several inclusions (inclusion.centers): contracted and recovered together or one after the
other. With the elastic model every order ends at the reference, the free matrix exerts equal
and opposite net forces on two fixed inclusions, and the metrics come per inclusion and for
the matrix between them. A two-inclusion network saved and loaded back runs bitwise the same."""
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENES, run_cli

pytestmark = pytest.mark.network

SETS = ["network.domain_size=12", "network.seed=2", "load.levels=[0.2]",
        "load.record_every=0.1", "output.xdmf=false"]
ORDERS = {"together": [], "listed": ["load.contract_order=listed", "load.recover_order=listed"],
          "reversed": ["load.contract_order=reversed", "load.recover_order=reversed"]}


def run(out, *sets):
    return run_cli("two-inclusions", out, [*SETS, *sets])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("inclusions")
    return {name: (base / name, run(base / name, *sets)) for name, sets in ORDERS.items()}


@pytest.mark.slow
def test_branches_of_each_order(runs):
    names = {k: [b["name"] for b in doc["branches"]] for k, (_, doc) in runs.items()}
    assert names["together"] == ["contraction", "recovery_0.2000"]
    assert names["listed"] == ["contraction", "contraction_inclusion2_0.2000",
                               "recovery_inclusion1_0.2000", "recovery_inclusion2_0.2000"]
    assert names["reversed"] == ["contraction", "contraction_inclusion1_0.2000",
                                 "recovery_inclusion2_0.2000", "recovery_inclusion1_0.2000"]
    strains = [s["inclusion_strains"] for s in runs["listed"][1]["states"]]
    assert strains[0] == [0.0, 0.0] and [0.2, 0.2] in strains and strains[-1] == [0.0, 0.0]
    assert [0.2, 0.0] in strains and [0.0, 0.2] in strains       # one at a time, both ways
    assert all(b["status"] == "complete" for _, doc in runs.values() for b in doc["branches"])


def test_every_order_returns_to_the_reference(runs):
    for out, doc in runs.values():
        end = doc["states"][-1]
        assert end["inclusion_strains"] == [0.0, 0.0]
        assert not end["flagged"] and end["energy"] < 1e-20 and end["max_displacement"] < 1e-9


def test_net_forces_on_two_fixed_inclusions_balance(runs):
    """The matrix is free: its only supports are the two inclusions, so the net forces on
    them cancel; they are not zero (the fixed centres hold the matrix against each other)."""
    for _, doc in runs.values():
        forces = np.array([s["inclusion_forces"] for s in doc["states"]])    # (states, 2, 2)
        scale = np.abs(forces).max()
        assert np.abs(forces.sum(axis=1)).max() <= 1e-9 * scale
    contracted = [s for s in runs["together"][1]["states"] if s["eps_r"] == 0.2][0]
    assert np.hypot(*contracted["inclusion_forces"][0]) > 1e-6


def test_metrics_per_inclusion_and_between(runs):
    out, _ = runs["together"]
    m = json.loads((out / "metrics.json").read_text())
    assert [i["inclusion"] for i in m["inclusions"]] == [2]
    assert m["inclusions"][0]["center"] == [2.25, 0.0]
    for lv in [m["levels"][0], m["inclusions"][0]["levels"][0]]:
        assert lv["contracted"]["psi1"]["region_total"]["2.0"] > 1e-3
        assert abs(lv["recovered"]["psi2"]["region_total"]["2.0"]) < 1e-9
    between = m["levels"][0]["contracted"]["between"]["1-2"]
    assert between["band"]["segments"] > 0 and between["control"]["segments"] > 0
    assert between["band"]["xi"] > 0
    assert m["reference"]["between"]["1-2"]["band"]["xi"] == 0.0


def test_a_saved_two_inclusion_network_runs_bitwise_the_same(runs, tmp_path):
    out, doc = runs["together"]
    loaded = run(tmp_path / "loaded", f"network.file='{out / 'network.geom.json'}'")
    assert [s["state_sha256"] for s in loaded["states"]] == \
        [s["state_sha256"] for s in doc["states"]]
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run",
                        str(SCENES / "two-inclusions.toml"),
                        *sum((["--set", s] for s in SETS), []), "--set",
                        f"network.file='{out / 'network.geom.json'}'", "--set",
                        "inclusion.centers=[[-2.0, 0.0], [2.25, 0.0]]", "--out",
                        str(tmp_path / "conflict")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "inclusion.centers" in p.stderr and "Traceback" not in p.stderr


def test_a_passive_inclusion_holds_its_shape(tmp_path):
    """strain_ratios [1, 0]: the second inclusion does not contract; the metrics take the
    contracted state where the first is at the level and the second at 0."""
    doc = run(tmp_path / "passive", "inclusion.strain_ratios=[1, 0]")
    strains = {tuple(s["inclusion_strains"]) for s in doc["states"]}
    assert strains == {(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)}
    m = json.loads((tmp_path / "passive" / "metrics.json").read_text())
    assert m["levels"][0]["contracted"]["psi1"]["region_total"]["2.0"] > 1e-3
    assert m["levels"][0]["recovered"] is not None


def test_inclusions_of_two_diameters(tmp_path):
    """inclusion.diameters [2, 1]: each inclusion is cut at its own circle, the file keeps
    both radii, the metrics of the second use its radius, and the run ends at the reference."""
    from fenics_fiber.network.files import load_network
    doc = run(tmp_path / "sizes", "inclusion.diameters=[2, 1]")
    net = load_network(tmp_path / "sizes" / "network.geom.json")
    assert net.inclusion_radii().tolist() == [1.0, 0.5]
    for c, R, k in zip(net.inclusion_centers(), net.inclusion_radii(), (0, 1)):
        on = net.attachment[net.attachment_owner() == k]
        assert np.hypot(*(net.nodes[on] - c).T) == pytest.approx(R, abs=1e-12)
    assert doc["states"][-1]["energy"] < 1e-20 and not doc["states"][-1]["flagged"]
    m = json.loads((tmp_path / "sizes" / "metrics.json").read_text())
    assert m["levels"][0]["contracted"]["between"]["1-2"]["band"]["segments"] > 0


def contracted_w(out, doc):
    from fenics_fiber.io.files import load_arrays
    last = [s for s in doc["states"] if s["eps_r"] == 0.2][0]
    return load_arrays(out / last["state_file"], last["state_sha256"])["w"], last


def test_compliant_inclusions_converge_to_the_rigid_pair(runs, tmp_path):
    """Two compliant disks (inclusion.models): each condensed at its own ports, contracting
    with its own strain; as their stiffness grows the contracted state approaches the rigid
    pair's as 1 / stiffness, and the net forces on them still cancel (the matrix is free)."""
    rigid, _ = contracted_w(*runs["together"])
    diffs = {}
    for ratio in (1e2, 1e5):
        out = tmp_path / f"c{ratio:g}"
        doc = run(out, "inclusion.models=['compliant', 'compliant']",
                  f"inclusion.stiffness_ratio={ratio}", "load.recovery=false")
        assert all(s["certified"] for s in doc["states"])
        assert doc["effects"]["inclusion"].count("compliant (stiffness ratio") == 2
        w, state = contracted_w(out, doc)
        forces = np.array(state["inclusion_forces"])
        assert np.abs(forces.sum(axis=0)).max() <= 1e-9 * np.abs(forces).max()
        diffs[ratio] = np.abs(w - rigid).max()
    assert diffs[1e2] > 1e-4
    assert diffs[1e5] / diffs[1e2] == pytest.approx(1e-3, rel=0.2)


def test_a_rigid_and_a_soft_inclusion(runs, tmp_path):
    """inclusion.models ['rigid', 'compliant'] with stiffness_ratios [1e8, 1e2]: the rigid one
    keeps its attachment nodes on its contracted circle exactly; the soft one lags behind
    its own (the fibers hold it back: by 7e-6 in strain here, for a disk of modulus
    1e2 EA / L_f^2) and the run recovers to the reference."""
    from fenics_fiber import load_scene
    from fenics_fiber.model.network import NetworkModel
    from fenics_fiber.network.files import load_network
    out = tmp_path / "mixed"
    doc = run(out, "inclusion.models=['rigid', 'compliant']",
              "inclusion.stiffness_ratios=[1e8, 1e2]")
    net = load_network(out / "network.geom.json")
    w, _ = contracted_w(out, doc)
    rigid, _ = contracted_w(*runs["together"])
    model = NetworkModel(load_scene(SCENES / "two-inclusions.toml",
                                    [*SETS, f"network.file='{out / 'network.geom.json'}'"]))
    u = w.reshape(-1, 3)[model.node_block[net.attachment], :2]
    u_rigid = rigid.reshape(-1, 3)[model.node_block[net.attachment], :2]
    owner = net.attachment_owner()
    rel = net.nodes[net.attachment] - net.inclusion_centers()[owner]
    assert np.abs(u[owner == 0] + 0.2 * rel[owner == 0]).max() < 1e-14
    two = owner == 1
    strain = np.einsum("ij,ij->i", -u[two], rel[two]) / np.hypot(*rel[two].T)**2
    strain_rigid = np.einsum("ij,ij->i", -u_rigid[two], rel[two]) / np.hypot(*rel[two].T)**2
    assert strain_rigid == pytest.approx(0.2, abs=1e-12)
    assert 1e-6 < 0.2 - strain.mean() < 1e-4       # the fibers hold the soft disk back
    assert doc["states"][-1]["energy"] < 1e-20 and not doc["states"][-1]["flagged"]


def test_each_inclusion_its_own_level_program(tmp_path):
    """inclusion.levels [[0.1, 0.2], [0.2, 0.1]]: the second inclusion contracts to 20% at the
    first level and relaxes to 10% at the second, on straight lines between the levels. The
    elastic state at the second level equals the one reached with strain ratios [1, 0.5] (the
    same strains by another path) to solver tolerance, and every recovery ends at the
    reference."""
    sets = ["load.levels=[0.1, 0.2]", "load.record_every=0.05"]
    doc = run(tmp_path / "own", *sets, "inclusion.levels=[[0.1, 0.2], [0.2, 0.1]]")
    strains = {s["eps_r"]: s["inclusion_strains"] for s in doc["states"]
               if s["phase"] == "contraction"}
    assert strains[0.05] == [0.05, 0.1] and strains[0.1] == [0.1, 0.2]
    assert strains[0.15] == pytest.approx([0.15, 0.15], abs=1e-15)
    assert strains[0.2] == [0.2, 0.1]
    ends = [s for s in doc["states"] if s["eps_r"] == 0.0 and s["phase"] == "recovery"]
    assert len(ends) == 2 and all(s["energy"] < 1e-20 and not s["flagged"] for s in ends)
    ratio = run(tmp_path / "ratio", *sets, "inclusion.strain_ratios=[1, 0.5]",
                "load.recovery=false")
    w_own, s_own = contracted_w(tmp_path / "own", doc)
    w_ratio, s_ratio = contracted_w(tmp_path / "ratio", ratio)
    assert s_own["inclusion_strains"] == s_ratio["inclusion_strains"] == [0.2, 0.1]
    assert np.abs(w_own - w_ratio).max() < 1e-8
    assert s_own["energy"] == pytest.approx(s_ratio["energy"], rel=1e-9)
