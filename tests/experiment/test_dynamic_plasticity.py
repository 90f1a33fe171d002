"""Plasticity on the dynamic path (8 L_f network, 20%): internal variables are committed at
every time step; out of reach it gives the elastic dynamic results to round-off; slowly and well
damped, the dynamic contraction yields as the static continuation does (rate independence in
the quasi-static limit); each level's dynamic contraction starts from the virgin matrix."""

import numpy as np
import pytest
from conftest import assert_same_to_roundoff, run_cli

pytestmark = pytest.mark.network

BASE = ["network.domain_size=8", "output.xdmf=false", "load.levels=[0.2]"]
PLASTIC = ["mechanisms.plasticity.enabled=true", "mechanisms.plasticity.yield_strain=0.002"]
DYNAMIC = ["solver.path='dynamic'", "dynamics.damping=1.0"]
VALUES = ("energy", "kinetic_energy", "residual", "newton_correction", "min_eigenvalue",
          "max_displacement", "excess_length_2Lf", "eps_r", "time")


def run(out, *sets):
    return run_cli("paper", out, [*BASE, *sets])


def contracted(doc, level):
    return [s for s in doc["states"] if s["phase"] == "contraction" and s["level"] == level][-1]


def test_out_of_reach_is_the_elastic_dynamic_path(tmp_path):
    elastic = run(tmp_path / "elastic", *DYNAMIC)
    null = run(tmp_path / "null", *DYNAMIC, "mechanisms.plasticity.enabled=true",
               "mechanisms.plasticity.yield_strain=10")
    assert len(null["states"]) == len(elastic["states"])
    assert_same_to_roundoff(elastic["states"], null["states"], VALUES, tmp_path / "elastic",
                            tmp_path / "null")
    assert all(s["plastic_elongation"] == 0.0 for s in null["states"])


def test_quasi_static_dynamics_yields_as_the_static_path(tmp_path):
    static = run(tmp_path / "static", *PLASTIC)
    dynamic = run(tmp_path / "dynamic", *PLASTIC, *DYNAMIC)
    a, b = contracted(static, None), contracted(dynamic, 0.2)
    assert a["eps_r"] == b["eps_r"] == 0.2 and a["plastic_elongation"] > 1e-4
    assert b["plastic_elongation"] == pytest.approx(a["plastic_elongation"], rel=1e-5)
    end_static, end_dynamic = static["states"][-1], dynamic["states"][-1]
    assert end_dynamic["plastic_elongation"] == pytest.approx(
        end_static["plastic_elongation"], rel=1e-5)
    assert end_dynamic["energy"] == pytest.approx(end_static["energy"], rel=1e-4)


@pytest.mark.slow
def test_each_dynamic_level_contracts_the_virgin_matrix(tmp_path):
    one = run(tmp_path / "one", *PLASTIC, *DYNAMIC)
    two = run(tmp_path / "two", *PLASTIC, *DYNAMIC, "load.levels=[0.1, 0.2]")
    a, b = contracted(one, 0.2), contracted(two, 0.2)
    assert contracted(two, 0.1)["plastic_elongation"] < a["plastic_elongation"]
    assert b["plastic_elongation"] == a["plastic_elongation"]
    assert np.load(tmp_path / "two" / b["state_file"])["w"].tobytes() == \
        np.load(tmp_path / "one" / a["state_file"])["w"].tobytes()
