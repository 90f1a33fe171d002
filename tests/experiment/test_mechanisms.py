"""Mechanisms on small networks: plasticity on 10 L_f (seed 1), cross-links on 8 L_f (seed 3,
where links form in every branch and break at the critical force, some in a cascade). Off
builds nothing; enabled out of reach gives the elastic
results to round-off (other kernels: conftest.assert_same_to_roundoff); plasticity and
cross-link formation are rate independent (the step halved
twice); every branch starts from its start state's internal variables and links, also when
recomputed from the files; links break at the critical force."""
import json
import subprocess

import numpy as np
import pytest
from conftest import assert_same_to_roundoff, run_cli

pytestmark = pytest.mark.network

BASE = ["load.levels=[0.2, 0.4]", "output.xdmf=false"]
PLASTIC_NETWORK = ["network.domain_size=10", "network.seed=1"]
LINK_NETWORK = ["network.domain_size=8", "network.seed=3"]
PLASTIC = ["mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002"]
VALUES = ("energy", "residual", "newton_correction", "min_eigenvalue", "negative_eigenvalues",
          "max_displacement", "excess_length_2Lf", "tension_fraction_2Lf", "eps_r")


def run(out, *sets, network=PLASTIC_NETWORK):
    return run_cli("paper", out, [*network, *BASE, *sets])


def run_links(out, *sets):
    return run(out, *sets, network=LINK_NETWORK)


@pytest.fixture(scope="module")
def elastic(tmp_path_factory):
    """The elastic run of the plasticity tests' network."""
    out = tmp_path_factory.mktemp("mech") / "elastic"
    return out, run(out)


@pytest.fixture(scope="module")
def elastic_links(tmp_path_factory):
    """The elastic run of the cross-link tests' network."""
    out = tmp_path_factory.mktemp("mech") / "elastic_links"
    return out, run_links(out)


@pytest.fixture(scope="module")
def plastic(tmp_path_factory):
    out = tmp_path_factory.mktemp("mech") / "plastic"
    return out, run(out, *PLASTIC)


def test_off_builds_nothing(elastic):
    _, doc = elastic
    assert doc["effects"]["mechanisms"] == []
    assert not any("plastic_elongation" in s for s in doc["states"])


def test_out_of_reach_thresholds_give_the_elastic_results(tmp_path, elastic, plastic):
    out, ref = elastic
    with pytest.raises(AssertionError):                 # the comparison sees a yield
        assert_same_to_roundoff(ref["states"], plastic[1]["states"], VALUES)
    doc = run(tmp_path / "null", "mechanisms.plasticity.enabled=true",
              "mechanisms.plasticity.yield_strain=10")
    assert doc["effects"]["mechanisms"] == ["plasticity"]
    assert_same_to_roundoff(ref["states"], doc["states"], VALUES, out, tmp_path / "null")
    assert all(t["plastic_elongation"] == 0.0 for t in doc["states"])


def ends(doc):
    """(energy, plastic elongation, dissipated energy) at each level and each recovery end."""
    return {(s["phase"], s["level"], s["eps_r"]): (s["energy"], s["plastic_elongation"],
                                                   s["dissipated_energy"])
            for s in doc["states"] if (s["phase"] == "recovery" and s["eps_r"] == 0.0)
            or (s["phase"] == "contraction" and s["eps_r"] in (0.2, 0.4))}


def test_plasticity_is_rate_independent(tmp_path, plastic):
    _, coarse = plastic
    fine = run(tmp_path / "fine", *PLASTIC, "load.record_every=0.005")   # steps / 4
    a, b = ends(coarse), ends(fine)
    assert a.keys() == b.keys() and len(a) == 4
    for key in a:
        assert b[key] == pytest.approx(a[key], rel=1e-6)
    # the mechanism acted: permanent elongation and a residual displacement after recovery
    assert a[("recovery", 0.4, 0.0)][1] > 0.0
    assert [s for s in coarse["states"] if s["phase"] == "recovery"][-1][
        "max_displacement"] > 1e-3


def test_each_recovery_starts_from_its_levels_internal_state(tmp_path, plastic):
    out, doc = plastic
    at = {s["level"]: s for s in doc["states"] if s["phase"] == "recovery"
          and s["eps_r"] == s["level"]}
    contraction = {s["eps_r"]: s for s in doc["states"] if s["phase"] == "contraction"}
    assert contraction[0.2]["plastic_elongation"] < contraction[0.4]["plastic_elongation"]
    for level in (0.2, 0.4):
        assert at[level]["plastic_elongation"] == contraction[level]["plastic_elongation"]
    # recomputed from the files alone (its record deleted): the same recovery, bitwise
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-a", str(out), str(copy)], check=True)
    (copy / "branches" / "recovery_0.2000.json").unlink()
    again = run(copy, *PLASTIC)
    old = [s for s in doc["states"] if s["level"] == 0.2]
    new = [s for s in again["states"] if s["level"] == 0.2]
    assert [{k: s[k] for k in VALUES + ("plastic_elongation",)} for s in old] == \
        [{k: s[k] for k in VALUES + ("plastic_elongation",)} for s in new]


FORMATION = ["mechanisms.formation.enabled=true"]
BRANCHES = ("contraction", "recovery_0.2000", "recovery_0.4000")


@pytest.fixture(scope="module")
def formed(tmp_path_factory):
    out = tmp_path_factory.mktemp("mech") / "formed"
    return out, run_links(out, *FORMATION)


def link_events(out):
    """Per branch: the (kind, segment pair) of every link event, in order, and the events."""
    records = {b: json.loads((out / "branches" / f"{b}.json").read_text()) for b in BRANCHES}
    events = {b: [e for e in r["solver"]["events"] if e["event"].startswith("link_")]
              for b, r in records.items()}
    return {b: [(e["event"], *e["segments"]) for e in ev] for b, ev in events.items()}, events


def final_energies(doc):
    return {(s["phase"], s["level"], s["eps_r"]): s["energy"] for s in doc["states"]
            if s["eps_r"] in (0.0, 0.2, 0.4) and s["how"] != "event"}


def test_formation_out_of_reach_gives_the_elastic_results(tmp_path, elastic_links):
    # a capture distance alone is never out of reach: elastic fibers pass through each
    # other (distance 0); at this angle only exactly parallel cells could link
    out, ref = elastic_links
    doc = run_links(tmp_path / "null", *FORMATION, "mechanisms.formation.max_angle=1e-9",
              "mechanisms.formation.capture_distance=1e-9")
    assert doc["effects"]["mechanisms"] == ["formation"]
    assert_same_to_roundoff(ref["states"], doc["states"], VALUES + ("potential",), out,
                            tmp_path / "null")
    assert all(t["links_formed"] == 0 for t in doc["states"])


@pytest.mark.slow
def test_formation_is_rate_independent_and_leaves_a_residue(tmp_path, formed, elastic_links):
    out, coarse = formed
    fine = run_links(tmp_path / "fine", *FORMATION, "load.record_every=0.005")   # steps / 4
    a, b = link_events(out)[0], link_events(tmp_path / "fine")[0]
    # the same links in the same order in every branch (a pair that grazes the capture
    # distance inside a step may form at another step: docs/model.md section 10; on this
    # network none does)
    assert a == b and len(a["contraction"]) > 10
    assert all(a[branch] for branch in BRANCHES)
    ea, eb = final_energies(coarse), final_energies(fine)
    assert ea.keys() == eb.keys()
    for key in ea:
        assert eb[key] == pytest.approx(ea[key], rel=1e-6)
    # the links hold the matrix deformed after recovery, a certified stable state
    end = [s for s in coarse["states"] if s["phase"] == "recovery"][-1]
    elastic_end = [s for s in elastic_links[1]["states"] if s["phase"] == "recovery"][-1]
    assert end["eps_r"] == 0.0 and not end["flagged"] and end["links"] > 0
    assert end["energy"] > 1e-4 > elastic_end["energy"]


@pytest.mark.slow          # beside the other users of `formed`: its run is made once
def test_every_event_is_located_or_said_not_to_be(formed):
    out, doc = formed
    events = link_events(out)[1]
    capture = doc["scene"]["mechanisms.formation"]["capture_distance"]
    formed_events = [e for ev in events.values() for e in ev if e["event"] == "link_formed"]
    located = [e for e in formed_events if e["located"]]
    assert len(located) > 0.8 * len(formed_events)
    for e in located:        # at the capture distance, to the bisection's resolution
        assert capture * (1 - 1e-3) < e["distance"] <= capture
    for e in formed_events:
        assert e["distance"] <= capture and 0.0 <= e["angle_deg"] <= 90.0


@pytest.mark.slow
def test_each_recovery_starts_from_its_levels_links(tmp_path, formed):
    out, doc = formed
    at = {s["level"]: s for s in doc["states"] if s["phase"] == "recovery"
          and s["eps_r"] == s["level"]}
    contraction = {s["eps_r"]: s for s in doc["states"] if s["phase"] == "contraction"
                   and s["how"] != "event"}
    for level in (0.2, 0.4):
        assert at[level]["links"] == contraction[level]["links"] > 0
        assert at[level]["links_formed"] == contraction[level]["links_formed"]
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-a", str(out), str(copy)], check=True)
    (copy / "branches" / "recovery_0.4000.json").unlink()
    again = run_links(copy, *FORMATION)
    keys = VALUES + ("links", "links_formed", "potential")
    old = [{k: s[k] for k in keys} for s in doc["states"] if s["level"] == 0.4]
    new = [{k: s[k] for k in keys} for s in again["states"] if s["level"] == 0.4]
    assert old == new


@pytest.mark.slow
def test_rupture_breaks_links_at_the_critical_force(tmp_path):
    doc = run_links(tmp_path / "rupture", *FORMATION, "mechanisms.rupture.enabled=true")
    assert doc["effects"]["mechanisms"] == ["formation", "rupture"]
    critical = 5 * np.pi**2 * doc["scene"]["material"]["EI"]
    crossings = cascades = 0
    for ev in link_events(tmp_path / "rupture")[1].values():
        broken = [e for e in ev if e["event"] == "link_broken"]
        for i, e in enumerate(broken):
            assert e["located"] and critical <= e["force"]
            if e["force"] < critical * (1 + 1e-3):  # just past it: the load is located to
                crossings += 1                      # 1e-6, forces rise steeply
            else:   # past it at once, when an earlier break at this load moved its share here
                assert i > 0 and broken[i - 1]["load"] == e["load"], e
                cascades += 1
    assert crossings and cascades
    for s in doc["states"]:
        assert s["links"] == s["links_formed"] - s["links_broken"]
