"""Mechanisms on a 10 L_f network: off builds nothing; enabled out of reach gives bitwise the
elastic results; plasticity is rate independent (the step halved twice); every branch starts
from its start state's internal variables, also when recomputed from the files."""
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENES

BASE = ["network.domain_size=10", "load.levels=[0.2, 0.4]", "output.xdmf=false"]
PLASTIC = ["mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002"]
VALUES = ("energy", "residual", "newton_correction", "min_eigenvalue", "negative_eigenvalues",
          "max_displacement", "excess_length_2Lf", "tension_fraction_2Lf", "eps_r")


def run(out, *sets):
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            *sum((["--set", s] for s in BASE + list(sets)), []), "--out", str(out)]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads((out / "results.json").read_text())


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


def test_out_of_reach_thresholds_give_bitwise_the_elastic_results(tmp_path, elastic):
    out, ref = elastic
    doc = run(tmp_path / "null", "mechanisms.plasticity.enabled=true",
              "mechanisms.plasticity.yield_strain=10")
    assert doc["effects"]["mechanisms"] == ["plasticity"]
    assert len(doc["states"]) == len(ref["states"])
    for s, t in zip(ref["states"], doc["states"]):
        assert {k: s[k] for k in VALUES} == {k: t[k] for k in VALUES}
        assert t["plastic_elongation"] == 0.0
        w_ref = np.load(out / s["state_file"])["w"]
        assert np.array_equal(np.load(tmp_path / "null" / t["state_file"])["w"], w_ref)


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
