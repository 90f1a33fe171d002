"""Axial plasticity against hand calculations: a straight cantilever pulled (or pushed) along its
axis by a dead tip force P = 0.02 EA, yield strain 0.01, hardening H = 0.2 EA, then unloaded.
Hand calculation: N = P everywhere; alpha = (P - EA eps_y) / H = 0.05; strain at the peak
P/EA + alpha = 0.07; permanent tip displacement alpha L = 0.05 L; unloading stiffness EA/L;
reloading is elastic up to the reached force (N_y + H alpha = P), plastic beyond it."""
import json
import subprocess
import sys

import dolfinx.fem
import numpy as np
import pytest
import ufl
from conftest import ROOT
from mpi4py import MPI

from fenics_fiber import load_scene
from fenics_fiber import compat
from fenics_fiber.model.beam_scene import BeamModel
from fenics_fiber.solver.continuation import Continuation

P, EPS_Y, H = 0.02, 0.01, 0.2
ALPHA = (P - EPS_Y) / H

SCENE = """
[geometry]
type = "straight"
elements = 4
[material]
EA = 1.0
GA = 0.5
EI = 1e-2
[load]
type = "tip_force"
alpha = 2.0
direction = [{d}, 0.0]
unload = true
[mechanisms.plasticity]
enabled = true
yield_strain = {eps_y}
hardening = {h}
tension_only = {tension_only}
[solver]
steps = 10
[output]
xdmf = false
"""


def scene_file(tmp_path, direction=1.0, tension_only="true", eps_y=EPS_Y):
    path = tmp_path / "axial.toml"
    path.write_text(SCENE.format(d=direction, eps_y=eps_y, h=H, tension_only=tension_only))
    return path


def run(tmp_path, **kw):
    path = scene_file(tmp_path, **kw)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run", str(path), "--out",
                        str(out)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads((out / "results.json").read_text())


def test_internal_variables_sit_at_the_forms_quadrature_points():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0], [3.0, 0.0]])
    mesh = compat.line_mesh(MPI.COMM_SELF, pts, np.array([[0, 1], [1, 2], [2, 3]]))
    Q = compat.quadrature_space(mesh, 2)
    q = dolfinx.fem.Function(Q)
    x = ufl.SpatialCoordinate(mesh)[0]
    compat.set_at_quadrature_points(q, compat.quadrature_expression(x**3, Q, 2))
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 2})
    # a point-by-point match: any permutation of the points within a cell changes the sum
    a = dolfinx.fem.assemble_scalar(compat.form(q * x * dx))
    b = dolfinx.fem.assemble_scalar(compat.form(x**4 * dx))
    assert a == pytest.approx(b, rel=1e-13)
    assert abs(a - 3.0**5 / 5) > 1e-3          # 2-point Gauss does not integrate x^4 exactly


def test_pull_and_release_leave_the_hand_calculated_permanent_elongation(tmp_path):
    doc = run(tmp_path)
    states = doc["states"]
    assert all(s["certified"] and s["stable"] for s in states)
    peak = max(states, key=lambda s: s["load"])
    assert peak["load"] == 1.0
    assert peak["tip"]["u_x"] == pytest.approx(P + ALPHA, rel=1e-12)
    assert peak["plasticity"]["plastic_elongation"] == pytest.approx(ALPHA, rel=1e-12)
    assert peak["plasticity"]["dissipated_energy"] == pytest.approx(EPS_Y * ALPHA, rel=1e-12)
    end = states[-1]
    assert end["load"] == 0.0
    assert end["tip"]["u_x"] == pytest.approx(ALPHA, rel=1e-12)     # 0.05 L exactly
    # unloading is elastic with stiffness EA/L: u = alpha + lam P L / EA
    unloading = states[states.index(peak):]
    for s in unloading:
        assert s["tip"]["u_x"] == pytest.approx(ALPHA + s["load"] * P, rel=1e-12)
        assert s["plasticity"]["plastic_elongation"] == pytest.approx(ALPHA, rel=1e-12)
    # before yield (lam < eps_y / P) the loading branch is elastic
    assert all(s["plasticity"]["plastic_elongation"] == 0.0 for s in states
               if s["load"] < EPS_Y / P and s["load"] <= peak["load"] and
               states.index(s) < states.index(peak))


@pytest.mark.parametrize("tension_only, expected", [("true", 0.0), ("false", -ALPHA)])
def test_pushing_yields_only_when_compression_may_yield(tmp_path, tension_only, expected):
    doc = run(tmp_path, direction=-1.0, tension_only=tension_only)
    end = doc["states"][-1]
    assert all(s["certified"] for s in doc["states"])
    assert end["plasticity"]["plastic_elongation"] == pytest.approx(expected, abs=1e-12)
    assert end["tip"]["u_x"] == pytest.approx(expected, abs=1e-12)


def test_reloading_is_elastic_up_to_the_reached_force_and_hardens_beyond(tmp_path):
    scene = load_scene(scene_file(tmp_path))
    model = BeamModel(scene, MPI.COMM_SELF)
    cont = Continuation(model.forms, model.bcs, model.set_load, model.f_ref, scene.solver,
                        MPI.COMM_SELF)
    plastic = model.forms.plasticity
    elongation = compat.form(plastic.ep_n * model.forms.dx)

    def state():
        return (model.value("end", "u_x"), dolfinx.fem.assemble_scalar(elongation))

    cont.run(1.0, 0.0)
    cont.run(0.0)
    cont.run(1.0)                  # back to the reached force: no new plastic strain
    u, ep = state()
    assert ep == pytest.approx(ALPHA, rel=1e-12) and u == pytest.approx(P + ALPHA, rel=1e-12)
    cont.run(1.1)                  # beyond it: hardening from N_y + H alpha on
    u, ep = state()
    alpha = (1.1 * P - EPS_Y) / H
    assert ep == pytest.approx(alpha, rel=1e-12)
    assert u == pytest.approx(1.1 * P + alpha, rel=1e-12)


def test_the_compiled_forms_serve_every_yield_strain_and_hardening(tmp_path):
    """The mechanism's numbers are a Constant of the forms, not literals: another yield
    strain or hardening compiles nothing new (equal signatures). And a model built when
    UFL's Constant counts cross a power of ten (UFL orders Constants by the text of their
    counts: "10" before "9") has the same forms, so that the round-off of a model does not
    depend on what the process built before it."""
    def forms(sets=()):
        return BeamModel(load_scene(scene_file(tmp_path), list(sets)), MPI.COMM_SELF).forms
    elastic = ["mechanisms.plasticity.enabled=false"]
    first, first_elastic = forms(), forms(elastic)
    other = forms(["mechanisms.plasticity.yield_strain=0.02",
                   "mechanisms.plasticity.hardening=0"])
    for model, sets in ((first, ()), (first_elastic, elastic)):
        while dolfinx.fem.Constant(model.V.mesh, 0.0).count() % 100 != 97:   # next: 98, 99, 100
            pass
        straddling = forms(sets)
        for name in ("residual", "jacobian", "strain_energy"):
            signature = getattr(model, name).signature()
            assert getattr(straddling, name).signature() == signature
            if model is first:
                assert getattr(other, name).signature() == signature
