"""Mechanisms on a 10 L_f network: off builds nothing; enabled out of reach gives the elastic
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

BASE = ["network.domain_size=10", "load.levels=[0.2, 0.4]", "output.xdmf=false"]
PLASTIC = ["mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002"]
VALUES = ("energy", "residual", "newton_correction", "min_eigenvalue", "negative_eigenvalues",
          "max_displacement", "excess_length_2Lf", "tension_fraction_2Lf", "eps_r")


def run(out, *sets):
    return run_cli("paper", out, [*BASE, *sets])


@pytest.fixture(scope="module")
def elastic(tmp_path_factory):
    out = tmp_path_factory.mktemp("mech") / "elastic"
    return out, run(out)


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
    return out, run(out, *FORMATION)


def link_events(out):
    """Per branch: the (kind, segment pair) of every link event, in order, and the events."""
    records = {b: json.loads((out / "branches" / f"{b}.json").read_text()) for b in BRANCHES}
    events = {b: [e for e in r["solver"]["events"] if e["event"].startswith("link_")]
              for b, r in records.items()}
    return {b: [(e["event"], *e["segments"]) for e in ev] for b, ev in events.items()}, events


def final_energies(doc):
    return {(s["phase"], s["level"], s["eps_r"]): s["energy"] for s in doc["states"]
            if s["eps_r"] in (0.0, 0.2, 0.4) and s["how"] != "event"}


def test_formation_out_of_reach_gives_the_elastic_results(tmp_path, elastic):
    # a capture distance alone is never out of reach: elastic fibers pass through each
    # other (distance 0); at this angle only exactly parallel cells could link
    out, ref = elastic
    doc = run(tmp_path / "null", *FORMATION, "mechanisms.formation.max_angle=1e-9",
              "mechanisms.formation.capture_distance=1e-9")
    assert doc["effects"]["mechanisms"] == ["formation"]
    assert_same_to_roundoff(ref["states"], doc["states"], VALUES + ("potential",), out,
                            tmp_path / "null")
    assert all(t["links_formed"] == 0 for t in doc["states"])


@pytest.mark.slow
def test_formation_is_rate_independent_and_leaves_a_residue(tmp_path, formed, elastic):
    out, coarse = formed
    fine = run(tmp_path / "fine", *FORMATION, "load.record_every=0.005")     # steps / 4
    a, b = link_events(out)[0], link_events(tmp_path / "fine")[0]
    # the same links in the same order; on this network one pair grazes the capture
    # distance inside a step of the recovery from 40% and forms later with the coarse step
    # (docs/model.md section 10), so there only the same links
    assert a["contraction"] == b["contraction"] and len(a["contraction"]) > 10
    assert a["recovery_0.2000"] == b["recovery_0.2000"]
    assert sorted(a["recovery_0.4000"]) == sorted(b["recovery_0.4000"])
    ea, eb = final_energies(coarse), final_energies(fine)
    assert ea.keys() == eb.keys()
    for key in ea:
        if key[:2] != ("recovery", 0.4):
            assert eb[key] == pytest.approx(ea[key], rel=1e-6)
    # the links hold the matrix deformed after recovery, a certified stable state
    end = [s for s in coarse["states"] if s["phase"] == "recovery"][-1]
    elastic_end = [s for s in elastic[1]["states"] if s["phase"] == "recovery"][-1]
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
    again = run(copy, *FORMATION)
    keys = VALUES + ("links", "links_formed", "potential")
    old = [{k: s[k] for k in keys} for s in doc["states"] if s["level"] == 0.4]
    new = [{k: s[k] for k in keys} for s in again["states"] if s["level"] == 0.4]
    assert old == new


@pytest.mark.slow
def test_rupture_breaks_links_at_the_critical_force(tmp_path):
    doc = run(tmp_path / "rupture", *FORMATION, "mechanisms.rupture.enabled=true")
    assert doc["effects"]["mechanisms"] == ["formation", "rupture"]
    critical = 5 * np.pi**2 * doc["scene"]["material"]["EI"]
    events = link_events(tmp_path / "rupture")[1]
    broken = [e for ev in events.values() for e in ev if e["event"] == "link_broken"]
    assert broken and all(e["located"] for e in broken)
    for e in broken:     # just past it: the load is located to 1e-6, forces rise steeply
        assert critical <= e["force"] < critical * (1 + 1e-3)
    for s in doc["states"]:
        assert s["links"] == s["links_formed"] - s["links_broken"]
