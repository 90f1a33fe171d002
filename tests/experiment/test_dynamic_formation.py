"""Cross-link formation on the dynamic path (8 L_f network, 20%): out of reach it gives the
elastic dynamic results to round-off; each event is located inside its time step (the step is
shortened until the criterion is just exceeded), so slowly and well damped the dynamic
contraction forms the links the static continuation forms, each at the capture distance."""

import pytest
from conftest import assert_same_to_roundoff, run_cli

pytestmark = pytest.mark.network

BASE = ["network.domain_size=8", "output.xdmf=false", "load.levels=[0.2]"]
FORMATION = ["mechanisms.formation.enabled=true"]
DYNAMIC = ["solver.path='dynamic'", "dynamics.damping=1.0"]
VALUES = ("energy", "kinetic_energy", "residual", "newton_correction", "min_eigenvalue",
          "max_displacement", "excess_length_2Lf", "eps_r", "time")


def run(out, *sets):
    return run_cli("paper", out, [*BASE, *sets])


def formed(doc) -> dict:
    return {tuple(e["segments"]): e for e in doc["solver"]["events"]
            if e["event"] == "link_formed"}


@pytest.mark.slow
def test_out_of_reach_is_the_elastic_dynamic_path(tmp_path):
    elastic = run(tmp_path / "elastic", *DYNAMIC)
    null = run(tmp_path / "null", *DYNAMIC, *FORMATION, "mechanisms.formation.max_angle=1e-9")
    assert len(null["states"]) == len(elastic["states"]) and not formed(null)
    assert_same_to_roundoff(elastic["states"], null["states"], VALUES, tmp_path / "elastic",
                            tmp_path / "null")


@pytest.mark.slow
def test_quasi_static_dynamics_forms_the_static_links(tmp_path):
    static = run(tmp_path / "static", *FORMATION)
    dynamic = run(tmp_path / "dynamic", *FORMATION, *DYNAMIC)
    a, b = formed(static), formed(dynamic)
    assert len(a) > 10 and set(a) == set(b)
    for e in b.values():           # located inside its time step, to event_tolerance
        assert e["located"] and e["time"] > 0
        assert e["distance"] == pytest.approx(0.01, rel=1e-5)
    # damping makes the dynamic path lag the static one a little (3-16% in load here)
    assert max(abs(b[k]["load"] / a[k]["load"] - 1) for k in a) < 0.25
    contracted = [[s for s in d["states"] if s["phase"] == "contraction"][-1]
                  for d in (static, dynamic)]
    assert contracted[0]["links"] == contracted[1]["links"] == len(a)
    assert contracted[1]["energy"] == pytest.approx(contracted[0]["energy"], rel=1e-2)
