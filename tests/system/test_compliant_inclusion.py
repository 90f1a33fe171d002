"""Compliant thermal inclusion: converges to the rigid limit as its stiffness grows."""
import numpy as np
import pytest
from conftest import SCENES

from fenics_fiber import scene
from fenics_fiber.experiment import network_program as network_run
from fenics_fiber.io.files import load_arrays

BASE = ["network.domain_size=10", "network.seed=1", "load.levels=[0.2]", "load.recovery=false",
        "output.xdmf=false"]


def contracted(tmp_path, name, *sets):
    s = scene.load(SCENES / "paper.toml", BASE + list(sets))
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
