"""The train_sweep program: train with cycles to one level, then sweep rising levels, each
recovered, and read out the change from the trained state. With the elastic model the read-out
is round-off at every level (no memory); with axial plasticity it is round-off up to the
trained level (each sweep cycle retraces the elastic recovery of the training) and grows above
it: the kink of a return-point memory, at exactly the trained level."""
import json
import subprocess
import sys

import pytest
from conftest import ROOT, SCENES

pytestmark = pytest.mark.network

SETS = ["network.domain_size=8", "load.levels=[0.1, 0.2, 0.3, 0.4, 0.5]",
        "load.program=train_sweep", "load.train_level=0.3", "load.cycles=2",
        "output.xdmf=false"]
PLASTIC = ["mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002"]


def run(out, *sets):
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            *sum((["--set", s] for s in [*SETS, *sets]), []), "--out", str(out)]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return (json.loads((out / "results.json").read_text()),
            json.loads((out / "metrics.json").read_text()))


@pytest.mark.slow
@pytest.mark.parametrize("model", ["elastic", "plastic"])
def test_the_read_out_has_a_kink_at_the_trained_level_only_with_a_mechanism(tmp_path, model):
    doc, metrics = run(tmp_path / model, *(PLASTIC if model == "plastic" else []))
    assert [b["name"] for b in doc["branches"]][:4] == [
        "train1_contraction", "train1_recovery", "train2_contraction", "train2_recovery"]
    assert all(b["status"] == "complete" for b in doc["branches"])
    readout = metrics["readout"]
    assert [t["cycle"] for t in readout["training"]] == [1, 2]
    sweep = readout["sweep"]
    assert [r["level"] for r in sweep] == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert not any(r["flagged"] for r in sweep)
    for r in sweep:
        below = r["level"] <= 0.3 or model == "elastic"
        if below:
            assert abs(r["xi"]["2.0"]) < 1e-12 and r["max_displacement"] < 1e-12, r
        else:
            assert r["xi"]["2.0"] > 1e-7 and r["max_displacement"] > 1e-5, r
    if model == "plastic":
        assert sweep[4]["xi"]["2.0"] > sweep[3]["xi"]["2.0"]          # grows above the kink
        t1, t2 = (t["xi"]["2.0"] for t in readout["training"])
        assert t1 > 1e-7 and t2 == pytest.approx(t1, rel=1e-9)         # trained in one cycle
    assert [r.get("stage") for r in doc["recoveries"]] == ["train"] * 2 + ["sweep"] * 5

