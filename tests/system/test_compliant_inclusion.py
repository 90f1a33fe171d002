"""Compliant thermal inclusion: converges to the rigid limit as its stiffness grows, with the
mechanisms too (the same links form, the same plastic elongation)."""
import numpy as np
import pytest
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.experiment import network_program as network_run
from fenics_fiber.io.files import load_arrays

pytestmark = pytest.mark.network

BASE = ["network.domain_size=10", "network.seed=1", "load.levels=[0.2]", "load.recovery=false",
        "output.xdmf=false"]


def contracted(tmp_path, name, *sets):
    s = load_scene(SCENES / "paper.toml", BASE + list(sets))
    (tmp_path / name).mkdir()
    r = network_run.run(s, tmp_path / name, progress=lambda *a: None)
    last = r["states"][-1]
    assert last["eps_r"] == pytest.approx(0.2)
    return load_arrays(tmp_path / name / last["state_file"], last["state_sha256"])["w"], r


def test_converges_to_rigid_limit_as_one_over_stiffness(tmp_path):
    rigid, _ = contracted(tmp_path, "rigid")
    diffs = {}
    for ratio in (1e2, 1e5):
        x, r = contracted(tmp_path, f"c{ratio:g}", "inclusion.model=compliant",
                          f"inclusion.stiffness_ratio={ratio}")
        assert all(s["certified"] for s in r["states"])
        assert "compliant" in r["effects"]["inclusion"]
        diffs[ratio] = np.abs(x - rigid).max()
    assert diffs[1e2] > 1e-4                                  # soft inclusion: visibly different
    assert diffs[1e5] / diffs[1e2] == pytest.approx(1e-3, rel=0.2)   # error ~ 1 / stiffness


MECHANISMS = ["mechanisms.formation.enabled=true", "mechanisms.plasticity.enabled=true",
              "mechanisms.plasticity.yield_strain=0.002"]


@pytest.mark.slow
def test_a_stiff_compliant_inclusion_makes_the_rigid_ones_events(tmp_path):
    _, rigid = contracted(tmp_path, "rigid", *MECHANISMS)
    _, soft = contracted(tmp_path, "soft", *MECHANISMS, "inclusion.model=compliant",
                         "inclusion.stiffness_ratio=1e5")

    def links(r):
        return [e["segments"] for e in r["solver"]["events"] if e["event"] == "link_formed"]
    assert len(links(rigid)) > 10 and links(soft) == links(rigid)
    assert all(s["certified"] for s in soft["states"])
    elongation = [r["states"][-1]["plastic_elongation"] for r in (rigid, soft)]
    assert elongation[0] > 0 and elongation[1] == pytest.approx(elongation[0], rel=1e-3)
