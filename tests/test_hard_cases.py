"""Hard cases on a small network (10 L_f): each ends certified, or stops with a clear error
naming the load level — never NaN, never an unconverged state reported as done."""
import math

import pytest

from conftest import SCENES
from fenics_fiber import network_run, scene

SMALL = ["network.domain_size=10", "output.xdmf=false"]


def run(tmp_path, *sets):
    s = scene.load(SCENES / "paper.toml", SMALL + list(sets))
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
