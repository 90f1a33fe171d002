"""The contraction-recovery program on a small network (10 L_f): certified states, branching,
resumability, and failure that stops only its own branch."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENES

from fenics_fiber import load_scene, scene
from fenics_fiber.experiment import network_program as network_run
from fenics_fiber.io.files import read_json, write_json

pytestmark = pytest.mark.network

SMALL = ["network.domain_size=10", "network.seed=2", "output.xdmf=false"]


def run(tmp_path, *overrides, name="run"):
    s = load_scene(SCENES / "paper.toml", SMALL + list(overrides))
    out = tmp_path / name
    out.mkdir(exist_ok=True)
    return network_run.run(s, out, progress=lambda *a: None), out


@pytest.fixture(scope="module")
def two_levels(tmp_path_factory):
    return run(tmp_path_factory.mktemp("net"), "load.levels=[0.1, 0.3]")


def test_states_carry_the_certificate_and_observables(two_levels):
    r, out = two_levels
    keys = {"phase", "eps_r", "level", "energy", "residual", "negative_eigenvalues",
            "min_eigenvalue", "flagged", "max_displacement", "excess_length_2Lf",
            "displacement_error_bound"}
    for s in r["states"]:
        assert keys <= set(s)
        assert s["flagged"] == (not s["stable"])
    phases = [s["phase"] for s in r["states"]]
    assert phases[0] == "contraction" and "recovery" in phases
    contraction = [s for s in r["states"] if s["phase"] == "contraction"]
    reached = {round(s["eps_r"], 9) for s in contraction}
    assert {0.1, 0.3} <= reached
    assert all(np.isclose(x, round(x / 0.02) * 0.02) or x in (0.1, 0.3) for x in reached)
    for level in (0.1, 0.3):
        rec = [s for s in r["states"] if s["phase"] == "recovery" and s["level"] == level]
        assert rec[0]["eps_r"] == pytest.approx(level) and rec[-1]["eps_r"] == 0.0
        steps = np.diff([s["eps_r"] for s in rec])
        assert np.all(steps < 0) and np.all(-steps <= 0.02 + 1e-12)  # recorded every 2%
    assert max(s["excess_length_2Lf"] for s in contraction) > 1e-3   # contraction buckles


def test_every_state_file_holds_its_own_state(two_levels):
    # state files are named by their index in the branch: states 1e-6 apart in eps_r
    # (near snaps) can never share one; each file reproduces its state's energy
    r, out = two_levels
    files = [s["state_file"] for s in r["states"]]
    assert len(set(files)) == len(files)
    for s in r["states"]:
        with np.load(out / s["state_file"]) as f:
            assert f["energy"].sum() == pytest.approx(s["energy"], rel=1e-9, abs=1e-25)


def test_recovery_summary_reports_the_return(two_levels):
    r, _ = two_levels
    assert [x["level"] for x in r["recoveries"]] == [0.1, 0.3]
    for x in r["recoveries"]:
        assert x["status"] == "complete"
        f = x["final"]
        assert f["eps_r"] == 0.0 and f["negative_eigenvalues"] == 0 and not f["flagged"]
        # whatever it is, it is measured: the paper's claim is tested, not assumed
        assert f["energy"] >= 0 and f["max_displacement"] >= 0


def test_branched_recovery_equals_an_independent_run(two_levels, tmp_path):
    r, _ = two_levels
    alone, _ = run(tmp_path, "load.levels=[0.3]")
    a = [s for s in r["states"] if s["phase"] == "recovery" and s["level"] == 0.3]
    b = [s for s in alone["states"] if s["phase"] == "recovery"]
    assert [round(s["eps_r"], 9) for s in a] == [round(s["eps_r"], 9) for s in b]
    for s, t in zip(a, b):
        assert s["energy"] == pytest.approx(t["energy"], rel=1e-6, abs=1e-20)
        assert s["excess_length_2Lf"] == pytest.approx(t["excess_length_2Lf"], rel=1e-6,
                                                       abs=1e-12)


def test_rerun_skips_finished_branches(two_levels):
    r, out = two_levels
    lines = []
    s = load_scene(SCENES / "paper.toml", SMALL + ["load.levels=[0.1, 0.3]"])
    again = network_run.run(s, out, progress=lines.append)
    assert sum("reused" in line for line in lines) == 3
    assert len(again["states"]) == len(r["states"])


def test_a_run_stopped_after_a_branch_s_last_mark_finishes_that_branch(two_levels, tmp_path):
    # killed between the record written at the last mark (status "partial") and the final
    # one: the rerun finishes the branch (its status, its perturbation return) as one run
    whole, out = two_levels
    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    path = cut / "branches" / "recovery_0.3000.json"
    rec = read_json(path)
    assert rec["status"] == "complete" and rec["perturbation_return"] is not None
    rec["status"] = "partial"
    del rec["perturbation_return"], rec["checksum"]
    write_json(path, rec)
    s = load_scene(SCENES / "paper.toml", SMALL + ["load.levels=[0.1, 0.3]"])
    lines = []
    r = network_run.run(s, cut, progress=lines.append)
    assert "  recovery_0.3000: resuming at eps_r = 0.0000" in lines
    for key in ("recoveries", "effects"):
        assert r[key] == whole[key]
    assert [b["status"] for b in r["branches"]] == ["complete"] * 3
    assert [{k: v for k, v in st.items() if k != "state_sha256"} for st in r["states"]] == \
        [{k: v for k, v in st.items() if k != "state_sha256"} for st in whole["states"]]


def test_failed_level_stops_only_its_branch(tmp_path):
    # 0.02 is reached in one easy step; 0.02 -> 0.3 must be one step of at most 8 Newton
    # iterations with no cutback room and no fallback: it fails; the recovery from 0.02 still
    # runs, the one from 0.3 is reported as not started
    r, out = run(tmp_path, "load.levels=[0.02, 0.3]", "load.record_every=0.3",
                 "solver.max_iterations=8", "solver.stabilisation='none'",
                 "solver.min_step=0.6", "solver.max_step=1.0")
    contraction = next(b for b in r["branches"] if b["name"] == "contraction")
    assert contraction["status"] == "failed" and "no converged equilibrium" in \
        contraction["error"]["message"]
    status = {x["level"]: x["status"] for x in r["recoveries"]}
    assert status[0.3] == "not_started" and status[0.02] == "complete"
    assert contraction["error"]["last_converged_load"] == pytest.approx(0.02)
    saved = json.loads((out / "branches" / "contraction.json").read_text())
    assert saved["states"] and all(s["certified"] for s in saved["states"])


def test_cli_run_writes_results(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "run",
                        str(SCENES / "paper.toml"), *sum((["--set", o] for o in SMALL), []),
                        "--set", "load.levels=[0.1]", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["effects"]["inclusion"] == "rigid" and doc["effects"]["network"]["n_segments"]
    assert doc["recoveries"][0]["status"] == "complete"


def test_strain_of_one_is_refused():
    with pytest.raises(scene.SceneError) as err:
        scene.load(SCENES / "paper.toml", ["load.levels=[0.5, 1.0]"])
    assert err.value.key == "load.levels"


def test_tension_fractions_use_a_threshold(two_levels):
    r, _ = two_levels
    for s in r["states"]:
        t, c = s["tension_fraction_2Lf"], s["compression_fraction_2Lf"]
        assert 0 <= t <= 1 and 0 <= c <= 1 and t + c <= 1 + 1e-12
        assert s["force_threshold"] >= 1e-12
    contracted = [s for s in r["states"] if s["phase"] == "contraction" and s["eps_r"] > 0.05]
    assert all(s["tension_fraction_2Lf"] + s["compression_fraction_2Lf"] > 0.5
               for s in contracted)
    # the recovered, unstressed network: round-off forces fall below the floor
    recovered = [s for s in r["states"] if s["phase"] == "recovery" and s["eps_r"] == 0.0]
    assert all(s["tension_fraction_2Lf"] == 0 and s["compression_fraction_2Lf"] == 0
               for s in recovered)


@pytest.mark.slow
@pytest.mark.faults
def test_killed_run_resumes_from_its_last_mark(tmp_path):
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            *sum((["--set", o] for o in SMALL), []), "--set", "load.levels=[0.1, 0.2, 0.3]",
            "--set", "load.record_every=0.005"]
    whole = tmp_path / "whole"
    subprocess.run(args + ["--out", str(whole)], check=True, capture_output=True, cwd=ROOT)
    cut = tmp_path / "cut"
    proc = subprocess.Popen(args + ["--out", str(cut)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    import time
    partial = cut / "branches" / "contraction.json"      # written at the first load mark
    while not partial.exists() and proc.poll() is None:
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    assert proc.returncode == -9, "the run ended before it could be interrupted"
    assert json.loads(partial.read_text())["status"] == "partial"
    p = subprocess.run(args + ["--out", str(cut)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0 and "contraction: resuming at" in p.stdout
    a = json.loads((whole / "results.json").read_text())["states"]
    b = json.loads((cut / "results.json").read_text())["states"]
    assert len(a) == len(b)
    for s, t in zip(a, b):
        assert (s["phase"], s["level"], s["eps_r"]) == (t["phase"], t["level"], t["eps_r"])
        assert s["energy"] == pytest.approx(t["energy"], rel=1e-9, abs=1e-25)
