"""Faults between and inside runs: kill -9 at random points (several in a row), damaged files
of every kind. After each, the rerun reports exactly what an uninterrupted run reports (every
state, every solver count) or refuses with one clear line; a damaged file is never used."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ENV_BEFORE_MPI, ROOT, SCENES, mpirun

pytestmark = [pytest.mark.faults, pytest.mark.network]

SETS = ["network.domain_size=8", "load.levels=[0.2, 0.4]", "output.xdmf=false"]
COUNTS = ("steps", "newton_iterations", "cutbacks", "failed_solves", "proximal_activations",
          "proximal_iterations", "branch_switches", "critical_points", "events")


def run_args(out, *sets):
    return [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            *sum((["--set", s] for s in SETS + list(sets)), []), "--out", str(out)]


def run(out, *sets):
    p = subprocess.run(run_args(out, *sets), capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return p


def comparable(run_dir):
    """What a run reports, without what may differ between equal runs (file hashes: a zip
    stores its write time; wall times)."""
    doc = json.loads((run_dir / "results.json").read_text())
    states = [{k: v for k, v in s.items() if k != "state_sha256"} for s in doc["states"]]
    return {"states": states, "solver": {k: doc["solver"][k] for k in COUNTS},
            "recoveries": doc["recoveries"],
            "branches": [{k: b[k] for k in ("name", "status", "level", "error")}
                         for b in doc["branches"]]}


def assert_same_report(a, b):
    ra, rb = comparable(a), comparable(b)
    assert len(ra["states"]) == len(rb["states"])
    for s, t in zip(ra["states"], rb["states"]):
        assert s == t
    assert ra == rb


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "whole"
    run(out)
    return out


@pytest.fixture(scope="module")
def fine_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "whole_fine"
    run(out, "load.record_every=0.005")
    return out


def copy_of(src, dst):
    subprocess.run(["cp", "-a", str(src), str(dst)], check=True)
    return dst


def damage(path, at=0.5, size=1024):
    """Zero `size` bytes in the middle of a file (what a bad disk block does)."""
    data = bytearray(path.read_bytes())
    i = int(len(data) * at)
    data[i:i + size] = bytes(min(size, len(data) - i))
    path.write_bytes(bytes(data))


# -- kills ---------------------------------------------------------------------------------------
def kill_after_new_states(proc, out, grow, timeout=300.0, ranks_only=False):
    """kill -9 the process group of `proc` once `grow` more state files exist under `out` than
    when it started (a point inside the work, however fast the machine); True if it was killed
    before it ended on its own. ranks_only: SIGTERM to the MPI ranks instead (what mpirun and
    a batch scheduler send them), and wait for them to end."""
    def count():
        return sum(1 for _ in out.rglob("*.npz")) if out.exists() else 0
    target, t0 = count() + grow, time.monotonic()
    while proc.poll() is None and count() < target and time.monotonic() - t0 < timeout:
        time.sleep(0.02)
    killed = proc.poll() is None
    if killed and ranks_only:
        subprocess.run(["pkill", "-TERM", "-P", str(proc.pid)], capture_output=True)
    elif killed:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # ranks that mpirun had started outside its process group (seen in a chroot) would outlive
    # it: they are found by the output directory on their command line; the next writer of
    # `out` starts once they are gone (they hold its lock until then)
    subprocess.run(["pkill", "-9", "-f", str(out)], capture_output=True)
    while subprocess.run(["pgrep", "-f", str(out)], capture_output=True).returncode == 0:
        time.sleep(0.05)
    return killed


@pytest.mark.slow
def test_sigterm_ends_a_run_in_one_line_and_the_rerun_is_uninterrupted(tmp_path,
                                                                       fine_reference):
    out = tmp_path / "terminated"
    proc = subprocess.Popen(run_args(out, "load.record_every=0.005"), cwd=ROOT,
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    def count():
        return sum(1 for _ in out.rglob("*.npz")) if out.exists() else 0
    while proc.poll() is None and count() < 6:
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be terminated"
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate()[1]
    assert proc.returncode == 143 and "Traceback" not in err
    assert err.strip().splitlines()[-1] == ("fenics-fiber: terminated (SIGTERM); rerun the "
                                            "same command to resume")
    assert (out / ".fenics_fiber.lock").read_text() == "" and not list(out.rglob("*.tmp*"))
    p = run(out, "load.record_every=0.005")
    assert "resuming at" in p.stdout or "reused" in p.stdout
    assert_same_report(out, fine_reference)


@pytest.mark.slow
def test_several_kills_of_a_run_then_the_uninterrupted_report(tmp_path, fine_reference):
    out = tmp_path / "killed"
    rng = np.random.default_rng(7)
    kills = 0
    for grow in rng.integers(2, 12, size=3):
        proc = subprocess.Popen(run_args(out, "load.record_every=0.005"), cwd=ROOT,
                                start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        kills += kill_after_new_states(proc, out, grow)
    assert kills >= 2, "the runs ended before they could be interrupted"
    p = run(out, "load.record_every=0.005")
    assert "resuming at" in p.stdout or "reused" in p.stdout
    assert_same_report(out, fine_reference)
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["invocations"]) == 4                 # each invocation listed


def study_args(out):
    return mpirun(2) + [sys.executable, "-m", "fenics_fiber.cli", "study",
                        str(SCENES / "paper.toml"), "--set", "study.seeds=[1, 2]",
                        *sum((["--set", s] for s in SETS + ["load.record_every=0.01"]), []),
                        "--out", str(out)]


def study_numbers(out):
    doc = json.loads((out / "study.json").read_text())
    counts = {s: {k: p["solver"][k] for k in COUNTS} for s, p in doc["provenance"].items()}
    return doc["levels"], doc["completed_seeds"], counts


@pytest.mark.slow
def test_several_kills_of_an_mpi_study_then_the_uninterrupted_numbers(tmp_path):
    env = dict(ENV_BEFORE_MPI)
    whole = tmp_path / "whole"
    p = subprocess.run(study_args(whole), capture_output=True, text=True, cwd=ROOT, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    out = tmp_path / "killed"
    rng = np.random.default_rng(3)
    proc = subprocess.Popen(study_args(out), cwd=ROOT, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert kill_after_new_states(proc, out, 4, ranks_only=True), "the study ended first"
    err = proc.stderr.read()         # SIGTERM: a rank says so and aborts the job with 143
    assert proc.returncode == 143 and "Traceback" not in err
    assert 1 <= err.count("terminated (SIGTERM); rerun the same command to resume") <= 2
    kills = 0
    for grow in rng.integers(2, 12, size=3):
        proc = subprocess.Popen(study_args(out), cwd=ROOT, env=env, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        kills += kill_after_new_states(proc, out, grow)
    assert kills >= 2, "the studies ended before they could be interrupted"
    p = subprocess.run(study_args(out), capture_output=True, text=True, cwd=ROOT, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    levels, seeds, counts = study_numbers(out)
    ref_levels, ref_seeds, ref_counts = study_numbers(whole)
    assert seeds == ref_seeds and counts == ref_counts
    assert json.dumps(levels) == json.dumps(ref_levels)       # every number, bitwise


# -- damaged files -------------------------------------------------------------------------------
def test_damaged_contraction_state_and_a_deleted_recovery(tmp_path, reference):
    # the case: the contraction's state at 0.4 (where the recovery starts) damaged and
    # the recovery's record deleted; the rerun must not start the recovery from bad data
    out = copy_of(reference, tmp_path / "run")
    doc = json.loads((out / "results.json").read_text())
    start = [s for s in doc["states"] if s["phase"] == "contraction"
             and s["eps_r"] == pytest.approx(0.4)][-1]
    damage(out / start["state_file"])
    (out / "branches" / "recovery_0.4000.json").unlink()
    p = run(out)
    assert start["state_file"] in p.stdout and "checksum" in p.stdout
    assert "recovery_0.2000: finished earlier, reused" in p.stdout
    assert_same_report(out, reference)


@pytest.mark.parametrize("how", ["truncate", "edit", "delete"])
def test_damaged_branch_record(tmp_path, reference, how):
    out = copy_of(reference, tmp_path / "run")
    path = out / "branches" / "contraction.json"
    if how == "truncate":
        path.write_bytes(path.read_bytes()[:5000])
    elif how == "edit":
        doc = json.loads(path.read_text())       # one number changed, its checksum kept
        doc["states"][1]["energy"] += 1.0
        path.write_text(json.dumps(doc))
    else:
        path.unlink()
    p = run(out)
    if how != "delete":
        assert "branches/contraction.json" in p.stdout and "recomputed" in p.stdout
    assert_same_report(out, reference)


def test_damaged_state_of_a_finished_recovery(tmp_path, reference):
    out = copy_of(reference, tmp_path / "run")
    doc = json.loads((out / "results.json").read_text())
    victim = [s for s in doc["states"] if s["phase"] == "recovery"][5]
    damage(out / victim["state_file"], size=64)
    p = run(out)
    assert victim["state_file"] in p.stdout
    assert "contraction: finished earlier, reused" in p.stdout
    assert_same_report(out, reference)


def test_damaged_run_record(tmp_path, reference):
    out = copy_of(reference, tmp_path / "run")
    (out / "run.json").write_text("{")
    p = run(out)
    assert "run.json" in p.stdout and p.stdout.count("finished earlier, reused") == 3
    assert_same_report(out, reference)


def test_results_and_fibers_are_verified_where_they_are_read(tmp_path, reference):
    from fenics_fiber.analysis.run_metrics import evaluate_run
    from fenics_fiber.io.files import DamagedFile
    out = copy_of(reference, tmp_path / "run")
    damage(out / "fibers.npz", size=256)
    with pytest.raises(DamagedFile, match="fibers.npz: fiber geometry fails its checksum"):
        evaluate_run(out)
    assert not (out / "metrics.json").exists()          # nothing stale is left behind
    (out / "results.json").write_text((out / "results.json").read_text()[:-10])
    with pytest.raises(DamagedFile, match="results.json: results is not complete JSON"):
        evaluate_run(out)
    run(out)                                            # a rerun rewrites both
    assert_same_report(out, reference)
    evaluate_run(out)


def test_a_different_scene_in_the_same_directory_is_refused(tmp_path, reference):
    out = copy_of(reference, tmp_path / "run")
    before = (out / "results.json").read_bytes()
    p = subprocess.run(run_args(out, "material.EI=2e-4"), capture_output=True, text=True,
                       cwd=ROOT)
    assert p.returncode == 2 and "material.EI" in p.stderr and "another scene" in p.stderr
    assert (out / "results.json").read_bytes() == before


@pytest.mark.slow
def test_changed_levels_extend_or_shrink_the_finished_work(tmp_path, reference):
    # [0.2] then [0.2, 0.4] extends the contraction; [0.4] after that reuses it
    out = tmp_path / "grow"
    run(out, "load.levels=[0.2]")
    p = run(out)
    assert "contraction: resuming at eps_r = 0.2000" in p.stdout
    assert "recovery_0.2000: finished earlier, reused" in p.stdout
    assert_same_report(out, reference)
    alone = tmp_path / "alone"
    run(alone, "load.levels=[0.4]")
    p = run(out, "load.levels=[0.4]")
    assert "contraction: finished earlier, reused" in p.stdout
    assert_same_report(out, alone)
