"""Step control, the proximal fallback, and failure that keeps every converged state."""
import json
import subprocess
import sys

import numpy as np
from conftest import ROOT, SCENES

from fenics_fiber import load_scene
from fenics_fiber.model.beam_scene import BeamModel
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.solver.problem import PathTest
from fenics_fiber.verification import elastica


def test_cutbacks_pass_what_one_step_cannot(run_scene):
    r = run_scene("cantilever", "load.alpha=10", "solver.steps=1", "solver.max_step=1",
                  "solver.max_iterations=8")
    assert r["error"] is None and r["solver"]["cutbacks"] >= 1
    exact = elastica.inextensible_cantilever_tip(10.0)
    assert abs(r["tip"]["u_y"] - exact["u_y"]) < 1e-3


def test_proximal_switches_on_only_where_newton_fails(run_scene):
    # one step, no room to cut: plain Newton fails, the pseudo-dynamic fallback must pass
    r = run_scene("cantilever", "load.alpha=10", "solver.steps=1", "solver.max_step=1",
                  "solver.min_step=0.9", "solver.max_iterations=8")
    assert r["error"] is None
    assert r["solver"]["proximal_activations"] == 1
    last = r["states"][-1]
    assert last["how"] == "proximal" and last["certified"] and last["stable"]
    exact = elastica.inextensible_cantilever_tip(10.0)
    assert abs(r["tip"]["u_y"] - exact["u_y"]) < 1e-3


def test_failure_names_load_level_and_keeps_converged_states(tmp_path):
    args = ["--set", "load.alpha=10", "--set", "solver.max_iterations=2",
            "--set", "solver.steps=4", "--set", "solver.min_step=0.1",
            "--set", "solver.stabilisation='none'"]
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run",
                        str(SCENES / "cantilever.toml"), *args, "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 3, p.stderr
    assert "no converged equilibrium at load" in p.stderr and "Traceback" not in p.stderr
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["error"]["load"] > doc["error"]["last_converged_load"] >= 0
    assert doc["states"] and doc["states"][-1]["load"] == doc["error"]["last_converged_load"]
    assert all(s["certified"] for s in doc["states"])
    assert doc["stable"] is False or doc["states"][-1]["load"] < 1.0



def test_a_solve_that_turns_non_finite_stops_at_once():
    """A Newton solve whose residual is not finite cannot recover (every later iterate is
    NaN): it stops there, failed, having counted only the iterations it took, and the next
    solve from a finite state converges as before."""
    s = load_scene(SCENES / "cantilever.toml", ["output.xdmf=false"])
    model = BeamModel(s)
    cont = Continuation(model.forms, model.bcs, model.set_load, model.f_ref, s.solver,
                        model.mesh.comm)
    start = cont.x.array.copy()
    cont.x.array[5] = np.nan
    assert cont.solve_at(0.1) == (False, 0)
    assert cont.stats.newton_iterations == 0 and cont.stats.failed_solves == 1
    cont.x.array[:] = start
    ok, n = cont.solve_at(0.1)
    assert ok and 0 < n < s.solver.max_iterations and cont.stats.newton_iterations == n


def test_a_solve_that_leaves_the_path_stops_at_that_iterate():
    """The predictor's path test stops a Newton solve at the first iterate farther from the
    prediction than its bound: failed, with the iterations it took. With a bound no iterate
    passes, the solve is the untested one, bit for bit."""
    s = load_scene(SCENES / "cantilever.toml", ["output.xdmf=false"])
    model = BeamModel(s)
    cont = Continuation(model.forms, model.bcs, model.set_load, model.f_ref, s.solver,
                        model.mesh.comm)
    start = cont.x.array.copy()
    ok, n = cont.solve_at(0.1)
    solved = cont.x.array.copy()
    moved = np.abs(solved - start).max()
    assert ok and n > 2 and moved > 0
    for bound, expected in ((1e-3 * moved, (False, 1)), (10 * moved, (True, n))):
        cont.x.array[:] = start
        test = cont.problem.iterate_test = PathTest(start.copy(), bound)
        assert cont.solve_at(0.1) == expected
        assert test.left is not expected[0]
    assert np.array_equal(cont.x.array, solved)


def _iterates(increments):
    """PETSc vectors whose successive max-norm differences are `increments`."""
    from petsc4py import PETSc
    x = np.zeros(4)
    out = [PETSc.Vec().createWithArray(x.copy(), comm=PETSc.COMM_SELF)]
    for d in increments:
        x[1] += d
        out.append(PETSc.Vec().createWithArray(x.copy(), comm=PETSc.COMM_SELF))
    return out


def test_newton_stops_as_converged_where_its_increments_stagnate_at_round_off():
    """Increments far below the certificate's tolerance that no longer decrease stop the
    solve as converged (AtRoundOff); increments still falling, or above the floor, do not."""
    import pytest

    from fenics_fiber.solver.problem import ROUND_OFF, AtRoundOff, RoundOffFloor
    tol = 1e-8
    floor = ROUND_OFF * tol
    for increments, stops in (([1e-3, 1e-7, 0.3 * floor, 0.2 * floor, 0.3 * floor], True),
                              ([1e-3, 1e-7, 0.9 * floor, 0.3 * floor, 1e-3 * floor], False),
                              ([1e-3, 2 * floor, 2 * floor, 2 * floor, 2 * floor], False)):
        test = RoundOffFloor(tol)
        iterates = _iterates(increments)
        if stops:
            for x in iterates[:-1]:
                test(x)
            with pytest.raises(AtRoundOff):
                test(iterates[-1])
        else:
            for x in iterates:
                test(x)
