"""The cycles program (load.program = "cycles"): with the elastic model every cycle returns to
the reference and repeats the first; with axial plasticity, where the recovery from a level is
elastic, every later cycle retraces that recovery (no new yield), so it repeats cycle 1 too."""
import json

import numpy as np
import pytest
from conftest import run_cli

pytestmark = pytest.mark.network

SETS = ["network.domain_size=8", "load.levels=[0.2, 0.4]", "load.program=cycles",
        "load.cycles=3", "output.xdmf=false"]
PLASTIC = ["mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002"]


def run(out, *sets):
    return run_cli("paper", out, [*SETS, *sets])


def last(states, phase, level, cycle):
    """The last state of one cycle's contraction (at the level) or recovery."""
    return [s for s in states if s["phase"] == phase and s.get("cycle", 1) == cycle
            and s["level"] in (None, level)
            and (phase == "recovery" or abs(s["eps_r"] - level) < 1e-9)][-1]


def w(out, state):
    return np.load(out / state["state_file"])["w"]


@pytest.mark.slow
@pytest.mark.parametrize("model", ["elastic", "plastic"])
def test_every_cycle_repeats_the_first(tmp_path, model):
    out = tmp_path / model
    doc = run(out, *(PLASTIC if model == "plastic" else []))
    names = [b["name"] for b in doc["branches"]]
    assert names[3:] == [f"cycle{k}_{p}_{lv}" for lv in ("0.2000", "0.4000") for k in (2, 3)
                         for p in ("contraction", "recovery")]
    assert all(b["status"] == "complete" for b in doc["branches"])
    for level in (0.2, 0.4):
        c1, r1 = last(doc["states"], "contraction", level, 1), \
            last(doc["states"], "recovery", level, 1)
        if model == "elastic":
            assert r1["energy"] < 1e-25 and r1["max_displacement"] < 1e-12
        else:                        # the premise: recovering from the level yields no more
            assert r1["plastic_elongation"] == pytest.approx(c1["plastic_elongation"],
                                                             rel=1e-12)
            assert c1["plastic_elongation"] > 0 and r1["energy"] > 1e-9
        for k in (2, 3):
            ck, rk = last(doc["states"], "contraction", level, k), \
                last(doc["states"], "recovery", level, k)
            assert ck["energy"] == pytest.approx(c1["energy"], rel=1e-9)
            assert rk["energy"] == pytest.approx(r1["energy"], rel=1e-9, abs=1e-25)
            scale = np.abs(w(out, c1)).max()
            assert np.abs(w(out, ck) - w(out, c1)).max() < 1e-9 * scale
            assert np.abs(w(out, rk) - w(out, r1)).max() < 1e-9 * scale
            assert not ck["flagged"] and not rk["flagged"]
            if model == "plastic":
                assert rk["plastic_elongation"] == pytest.approx(r1["plastic_elongation"],
                                                                 rel=1e-12)
    cycles = [r.get("cycle", 1) for r in doc["recoveries"]]
    assert cycles == [1, 1, 2, 3, 2, 3]
    metrics = json.loads((out / "metrics.json").read_text())
    assert [c["cycle"] for c in metrics["cycles"]] == [2, 3]
    for c in metrics["cycles"]:
        for lv, first in zip(c["levels"], metrics["levels"]):
            assert lv["recovered"]["psi2"]["region_total"]["2.0"] == pytest.approx(
                first["recovered"]["psi2"]["region_total"]["2.0"], rel=1e-6, abs=1e-12)


def test_a_cycles_run_resumes_and_reuses_its_branches(tmp_path):
    first = run(tmp_path / "a")
    again = run(tmp_path / "a")
    assert sorted(again["invocations"][-1]["reused"]) == sorted(b["name"]
                                                                 for b in first["branches"])
    assert [s["energy"] for s in again["states"]] == [s["energy"] for s in first["states"]]
