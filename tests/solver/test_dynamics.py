"""Implicit-dynamic path: building blocks against hand-computed cases, and a small network."""
import numpy as np
import pytest
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.experiment import network_program as network_run
from fenics_fiber.solver.dynamics import rigid_split, smoothstep


def test_smoothstep_ends_flat():
    assert smoothstep(0) == 0 and smoothstep(1) == 1 and smoothstep(0.5) == pytest.approx(0.5)
    h = 1e-6
    assert abs(smoothstep(h) / h) < 1e-9 and abs((1 - smoothstep(1 - h)) / h) < 1e-9
    s = np.linspace(0, 1, 101)
    assert np.all(np.diff([smoothstep(x) for x in s]) >= 0)


def test_rigid_split_of_rotation_translation_and_deformation():
    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 3, size=(50, 2))
    phi, t = 1e-3, np.array([2e-4, -1e-4])
    du = t + phi * np.column_stack([-x[:, 1], x[:, 0]])
    out = rigid_split(du, np.full(50, phi), x, (0, 0))
    assert out["rigid_fraction"] == pytest.approx(1.0, abs=1e-12)
    assert out["rotation"] == pytest.approx(phi) and np.allclose(out["translation"], t)
    # a pure radial dilation has no rigid part
    out = rigid_split(1e-3 * x, np.zeros(50), x, (0, 0))
    assert out["rigid_fraction"] < 0.05


@pytest.mark.network
def test_small_network_quasi_static_dynamics(tmp_path):
    s = load_scene(SCENES / "paper.toml", ["network.domain_size=10", "network.seed=1",
                                           "output.xdmf=false", "solver.path=dynamic",
                                           "load.levels=[0.3]"])
    r = network_run.run(s, tmp_path, progress=lambda *a: None)
    rec = r["recoveries"][0]
    assert rec["status"] == "complete"
    sr = rec["static_resolve"]
    assert sr["converged"] and sr["energy"] < 1e-20      # the static re-solve returns exactly
    assert rec["final"]["kinetic_energy"] is not None
    assert 0 <= sr["rigid_fraction"] <= 1
    dyn = [x for x in r["states"] if x["how"] == "dynamic"]
    assert dyn and all("time" in x and "kinetic_energy" in x for x in dyn)
    times = [x["time"] for x in dyn if x["phase"] == "recovery"]
    assert times == sorted(times) and times[-1] == pytest.approx(200.0)   # ramp + hold
    assert r["timing"]["dynamics"]["time_steps"] >= 400
