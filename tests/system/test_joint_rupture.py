"""Rupture of the network's own joints (mechanisms.rupture.applies_to = 'all') against hand
calculations: a straight chain inclusion - joint - clamp breaks at the critical force at the
load N_c (2 L / EA + 1 / k_u) / R (two bars and the weld in series) and carries nothing after;
in a three-segment star the most loaded end is released at the critical force, the others
stay welded; the interaction criterion fires on its surface; a piece cut free is held where
it was; out of reach, the split and welded network is the plain one to the weld's slip; on a
network the releases do not depend on the step."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENES

from fenics_fiber.model.joints import JointWelds

pytestmark = pytest.mark.network

R, L, EA, EI, K = 1.0, 2.0, 1.0, 1e-4, 1e6
RUPTURE = ["mechanisms.rupture.enabled=true", "mechanisms.rupture.applies_to=all"]


def network(path, nodes, segments, domain):
    """A network file; the nodes within 0.5 L_f of the domain's edge are clamped."""
    path.write_text(json.dumps({
        "format": "fenics_fiber.network/1", "nodes": nodes, "segments": segments,
        "attachment": [0], "inclusion": {"center": [0.0, 0.0], "radius": R},
        "domain_size": domain}))
    return path


def run(out, *sets):
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            *sum((["--set", s] for s in ["output.xdmf=false", "network.boundary=clamped",
                                         "load.levels=[0.2]", *sets]), []), "--out", str(out)]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Warning" not in p.stderr
    return json.loads((out / "results.json").read_text())


def released(doc):
    return [e for e in doc["solver"]["events"] if e["event"] == "joint_released"]


def after(doc, load):
    return [s for s in doc["states"] if s["phase"] == "contraction" and s["eps_r"] > load]


def test_a_straight_chain_breaks_at_the_critical_force(tmp_path):
    chain = network(tmp_path / "chain.geom.json", [[R, 0], [R + L, 0], [R + 2 * L, 0]],
                    [[0, 1], [1, 2]], 10.0)
    doc = run(tmp_path / "out", f"network.file={chain}", *RUPTURE,
              "mechanisms.rupture.critical_force=10")
    critical = 10 * math.pi**2 * EI
    (event,) = released(doc)
    assert event["located"] and event["node"] == 1 and event["detached"] == []
    assert event["load"] == pytest.approx(critical * (2 * L / EA + 1 / K) / R, rel=1e-6)
    assert event["force"] == pytest.approx(critical, rel=1e-6)
    assert event["shear"] == pytest.approx(0.0, abs=1e-12)
    later = after(doc, event["load"])
    assert later and all(s["energy"] < 1e-25 and s["joint_ends_released"] == 1 for s in later)
    assert all(s["certified"] for s in doc["states"])


def test_a_star_releases_its_most_loaded_end(tmp_path):
    c = math.cos(math.radians(45))
    J = [R + L, 0.0]
    star = network(tmp_path / "star.geom.json",
                   [[R, 0], J, [J[0] + L * c, L * c], [J[0] + L * c, -L * c]],
                   [[0, 1], [1, 2], [1, 3]], 9.0)
    doc = run(tmp_path / "out", f"network.file={star}", *RUPTURE,
              "mechanisms.rupture.critical_force=10")
    (event,) = released(doc)                # the radial segment: the outer two share its load
    assert event["segment"] == 0 and event["force"] == pytest.approx(10 * math.pi**2 * EI,
                                                                      rel=1e-6)
    later = after(doc, event["load"])
    assert later and all(s["energy"] < 1e-25 for s in later)   # it carries nothing after
    assert all(s["joint_ends_released"] == 1 for s in later)   # the other two stay welded


def test_the_interaction_criterion_fires_on_its_surface(tmp_path):
    """An L: the radial segment pulls the joint, which bends the perpendicular one."""
    ell = network(tmp_path / "ell.geom.json", [[R, 0], [2.5, 0], [2.5, 3.0]],
                  [[0, 1], [1, 2]], 6.8)
    crit = {"critical_force": 1.0, "critical_shear": 0.02, "critical_moment": 0.02}
    doc = run(tmp_path / "out", f"network.file={ell}", *RUPTURE,
              "mechanisms.rupture.criterion=interaction",
              *[f"mechanisms.rupture.{k}={v}" for k, v in crit.items()])
    event = released(doc)[0]
    N, V, M = event["force"], event["shear"], event["moment"]
    Nc, Vc = (crit[k] * math.pi**2 * EI for k in ("critical_force", "critical_shear"))
    assert (N / Nc) ** 2 + (V / Vc) ** 2 + (M / (crit["critical_moment"] * EI)) ** 2 == \
        pytest.approx(1.0, rel=1e-5)
    assert abs(V / Vc) + abs(M / (crit["critical_moment"] * EI)) > 0.1   # not axial alone
    axial = run(tmp_path / "axial", f"network.file={ell}", *RUPTURE,
                "mechanisms.rupture.critical_force=1")
    assert not released(axial) or released(axial)[0]["load"] > event["load"]


def test_a_piece_cut_free_is_held_where_it_was():
    """Three segments in a row between two supported blocks (0 and 5), joints at blocks 1|2
    and 3|4: releasing both ends of the middle segment cuts it free."""
    welds = JointWelds(node=np.array([1, 1, 2, 2]), segment=np.array([0, 1, 1, 2]),
                       block=np.array([1, 2, 3, 4]), far=np.array([0, 3, 2, 5]),
                       k_u=K, k_t=K * EI, constrained=np.zeros(0, int),
                       pieces=(np.array([[0, 1, 6], [2, 3, 7], [4, 5, 8]]), np.arange(3),
                               np.array([[0, 1], [2, 3], [4, 5]]), np.array([0, 5])))
    w = np.arange(27, dtype=float) * 1e-3
    assert welds.release(1, w) == [] and welds.measures()["detached_segments"] == 0
    assert welds.release(2, w) == [1]
    assert welds.measures() == {"joint_ends_released": 2, "detached_segments": 1}
    held = sorted(welds.held.tolist())
    assert held == sorted(3 * b + c for b in (2, 3, 7) for c in range(3))
    assert np.array_equal(welds.anchor, w[welds.held])
    again = JointWelds(welds.node, welds.segment, welds.block, welds.far, K, K * EI,
                       np.zeros(0, int), (welds.cell_blocks, welds.cell_segment,
                                          welds.seg_blocks, np.array([0, 5])))
    again.restore(welds.arrays())
    assert again.measures() == welds.measures()
    with pytest.raises(ValueError):
        again.restore(welds.arrays() | {"joint_end_active": np.array([1, 2, 1, 1])})


def test_out_of_reach_the_welded_network_is_the_plain_one(tmp_path):
    sets = ["network.domain_size=10", "network.boundary=free", "load.recovery=false"]
    plain = run(tmp_path / "plain", *sets)
    welded = run(tmp_path / "welded", *sets, *RUPTURE, "mechanisms.rupture.critical_force=1e5")
    assert not released(welded) and welded["effects"]["mechanisms"] == ["rupture"]
    a, b = plain["states"][-1], welded["states"][-1]
    assert a["eps_r"] == b["eps_r"] == 0.2
    assert b["energy"] == pytest.approx(a["energy"], rel=1e-4)        # slip ~ force / k_u
    assert b["max_displacement"] == pytest.approx(a["max_displacement"], rel=1e-4)
    ends = [np.load(tmp_path / n / "fibers.npz")["seg_blocks"] for n in ("plain", "welded")]
    u = [np.load(tmp_path / n / s["state_file"])["w"].reshape(-1, 3)[e, :2]
         for n, s, e in (("plain", a, ends[0]), ("welded", b, ends[1]))]
    assert np.abs(u[0] - u[1]).max() < 1e-4 * np.abs(u[0]).max()


@pytest.mark.slow
def test_joint_rupture_is_rate_independent_on_a_network(tmp_path):
    """10 L_f network, N_c = 0.5 segment Euler loads, 20/40%: the same ends are released in
    the same order at the same loads (to the event tolerance) when the step is divided by 4,
    and every recovery returns to the reference (the reference is stress-free whatever the
    joints' topology: rupture alone leaves no residue)."""
    sets = ["network.domain_size=10", "network.boundary=free", "load.levels=[0.2, 0.4]",
            *RUPTURE, "mechanisms.rupture.critical_force=0.5"]
    coarse = run(tmp_path / "coarse", *sets, "load.record_every=0.02")
    fine = run(tmp_path / "fine", *sets, "load.record_every=0.005")
    a, b = released(coarse), released(fine)
    assert len(a) > 3 and [(e["node"], e["segment"]) for e in a] == \
        [(e["node"], e["segment"]) for e in b]
    assert all(e["located"] for e in a + b)
    assert max(abs(e["load"] / f["load"] - 1) for e, f in zip(a, b)) < 2e-6
    for doc in (coarse, fine):
        ends = [s for s in doc["states"] if s["phase"] == "recovery" and s["eps_r"] == 0.0]
        assert len(ends) == 2 and all(s["energy"] < 1e-25 and s["certified"] for s in ends)
        assert ends[-1]["joint_ends_released"] == len(a)
