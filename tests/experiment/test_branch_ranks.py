"""One network's recoveries as tasks on two MPI ranks: the same states as one rank (bitwise),
a rank killed mid-task then the same command, and a damaged start state recomputed."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from conftest import ENV_BEFORE_MPI, ROOT, SCENES, mpirun

pytestmark = [pytest.mark.mpi, pytest.mark.faults, pytest.mark.network]

SETS = ["network.domain_size=10", "load.levels=[0.2, 0.3, 0.4, 0.5]", "output.xdmf=false"]
COUNTS = ("steps", "newton_iterations", "cutbacks", "failed_solves", "critical_points",
          "events")


def command(out, ranks=1, *sets):
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
           *sum((["--set", s] for s in SETS + list(sets)), []), "--out", str(out)]
    if ranks > 1:
        cmd = mpirun(ranks) + cmd
    return cmd


def run(out, ranks=1, *sets):
    p = subprocess.run(command(out, ranks, *sets), capture_output=True, text=True, cwd=ROOT,
                       env=ENV_BEFORE_MPI, timeout=600)
    assert p.returncode == 0, p.stdout[-1500:] + p.stderr[-1500:]
    return p


def report(out):
    """What a run reports, without what differs between equal runs (file hashes, times)."""
    doc = json.loads((out / "results.json").read_text())
    return {"states": [{k: v for k, v in s.items() if k != "state_sha256"}
                       for s in doc["states"]],
            "solver": {k: doc["solver"][k] for k in COUNTS}, "recoveries": doc["recoveries"],
            "branches": [{k: b[k] for k in ("name", "status", "level", "error")}
                         for b in doc["branches"]], "effects": doc["effects"]}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("ranks") / "serial"
    run(out)
    return out


@pytest.mark.slow
def test_two_ranks_give_the_serial_run_bitwise(serial, tmp_path):
    p = run(tmp_path / "two", 2)
    assert "[rank 1] recovery_" in p.stdout            # the other rank took recoveries
    assert report(tmp_path / "two") == report(serial)
    metrics = [json.loads((d / "metrics.json").read_text())["levels"]
               for d in (serial, tmp_path / "two")]
    assert metrics[0] == metrics[1]
    inv = json.loads((tmp_path / "two" / "results.json").read_text())["invocations"][-1]
    assert sorted(inv["computed"]) == sorted(
        ["contraction"] + [f"recovery_{x:.4f}" for x in (0.2, 0.3, 0.4, 0.5)])
    assert inv["reused"] == []


@pytest.mark.slow
def test_a_rank_killed_mid_task_then_the_same_command(serial, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(command(out, 2), cwd=ROOT, env=ENV_BEFORE_MPI,
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.monotonic()       # kill once a recovery has saved states
    while proc.poll() is None and time.monotonic() - t0 < 300 and \
            not any(p.is_dir() and any(p.iterdir()) for p in (out / "states").glob("recovery_*")):
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before a recovery could be interrupted"
    ranks = subprocess.run(["pgrep", "-f", f"fenics_fiber.cli run .*{out}"],
                           capture_output=True, text=True).stdout.split()
    os.kill(int(ranks[-1]), signal.SIGKILL)                  # one rank, mid-task
    proc.wait(timeout=300)
    subprocess.run(["pkill", "-9", "-f", str(out)], capture_output=True)
    while subprocess.run(["pgrep", "-f", str(out)], capture_output=True).returncode == 0:
        time.sleep(0.05)
    assert not (out / "results.json").exists()
    run(out, 2)
    assert report(out) == report(serial)


def test_a_damaged_start_state_is_recomputed(serial, tmp_path):
    out = tmp_path / "damaged"
    shutil.copytree(serial, out)
    doc = json.loads((out / "results.json").read_text())
    at = next(s for s in doc["states"] if s["phase"] == "contraction" and s["eps_r"] == 0.4)
    (out / at["state_file"]).write_bytes(b"damaged")
    p = run(out, 2)
    assert "recomputed" in p.stdout
    assert report(out) == report(serial)
