"""Scenes the fuzzing campaigns found failing, kept as they were drawn (tests/data/fuzz/):
each now runs to exit 0 or 3 with its error in one line."""
import json
import subprocess
import sys

import pytest
from conftest import ROOT, SCENES

pytestmark = pytest.mark.network

DATA = ROOT / "tests" / "data" / "fuzz"


def run_drawn(name: str, base: str, out):
    sets = [s for s in (DATA / f"{name}.txt").read_text().split("\n") if s]
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / base),
                        *sum((["--set", s] for s in sets), []), "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode in (0, 3) and "internal error" not in p.stderr, p.stderr[-1000:]
    return p, json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_a_critical_point_at_the_last_state_does_not_stall_the_steps(tmp_path):
    """A compression column, solver.grow = 1, plasticity, unload: its critical point lies at
    the last state. The step once became the 3e-17 distance to it, never grew back, reached
    0 and divided by zero. Now every step stays far above round-off and the run ends."""
    _, doc = run_drawn("critical-point-at-the-last-state", "cantilever.toml", tmp_path)
    assert doc["solver"]["critical_points"]             # it did pass critical points
    assert min(s["step"] for s in doc["states"][1:]) > 1e-9


@pytest.mark.slow
def test_a_diverged_iterate_stops_the_branch_in_one_line(tmp_path):
    """Formation with rtol = atol = 0.1 and links 7e9 times stiffer: Newton accepted an
    iterate with fibers 2e11 L_f long, and the contact search asked for 19 TiB (out of
    memory, exit 2). Now the branch stops there with its error ("no contact search at this
    state", exit 3; on dolfinx 0.9 the same scene stops a step earlier, at a load Newton
    cannot pass)."""
    p, doc = run_drawn("diverged-iterate-in-the-contact-search", "paper.toml", tmp_path)
    assert p.returncode == 3 and "out of memory" not in p.stderr
    assert doc["error"]["message"] and doc["states"]
    assert p.stderr.strip().splitlines()[-1].startswith("fenics-fiber: stopped: ")


@pytest.mark.slow
def test_a_diverged_iterate_with_long_cells_near_each_other_stops_its_branch(tmp_path):
    """A 4 L_f lab network, train_sweep, formation and plasticity, rtol = 0.1: a recovery's
    iterate has few fiber samples in all but long cells next to each other, and comparing
    every pair of their samples asked for 2.8 TiB (out of memory, exit 2, in the middle of
    the program). Now that branch stops with its error and the run ends with exit 3."""
    p, doc = run_drawn("diverged-iterate-with-long-cells-near-each-other", "paper.toml",
                       tmp_path)
    assert "out of memory" not in p.stderr and doc["states"]


def test_a_subnormal_critical_tolerance_still_locates_the_critical_point(tmp_path):
    """A 0.001-long beam under end rotation with solver.critical_tolerance = 5e-324: the
    bisection's tolerance, that times a load below 1, underflowed to 0 and scipy's brentq
    refused it (internal error, exit 1). Now the tolerance is never below brentq's own
    relative floor, and the run ends."""
    _, doc = run_drawn("subnormal-critical-tolerance", "cantilever.toml", tmp_path)
    assert doc["solver"]["critical_points"]
    assert all(c["uncertainty"] > 0 for c in doc["solver"]["critical_points"])
