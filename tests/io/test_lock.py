"""One writer per output directory (fenics_fiber.io.lock): a second writer of a held directory,
or of a directory inside one, gets one line naming the holder and exit 2; a lock left by a
process killed with SIGKILL is taken over with a note; two runs started together on one
directory: one runs, the other is refused."""
import json
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, SCENES

from fenics_fiber.io.lock import LOCK_NAME, DirectoryLocked, OutputLock

pytestmark = pytest.mark.faults

HOLD = ("import sys, time; from fenics_fiber.io.lock import OutputLock\n"
        "with OutputLock(sys.argv[1], 'holder-command'):\n"
        "    print('held', flush=True); time.sleep(600)\n")


@pytest.fixture
def holder(tmp_path):
    """A process holding tmp_path/held; yields (directory, process)."""
    d = tmp_path / "held"
    d.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], stdout=subprocess.PIPE,
                            text=True, cwd=ROOT)
    assert proc.stdout.readline().strip() == "held"
    yield d, proc
    proc.kill()
    proc.wait()


def cli(*args):
    return subprocess.run([sys.executable, "-m", "fenics_fiber.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def refused_by_holder(p, directory, pid):
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert str(directory) in lines[0] and "holder-command" in lines[0]
    assert f"pid {pid}" in lines[0] and "Traceback" not in p.stderr


def test_every_writing_command_refuses_a_held_directory(holder):
    d, proc = holder
    refused_by_holder(cli("run", SCENES / "cantilever.toml", "--out", d), d, proc.pid)
    refused_by_holder(cli("network", SCENES / "paper.toml", "--set", "network.domain_size=6",
                          "--out", d), d, proc.pid)
    refused_by_holder(cli("study", SCENES / "paper.toml", "--set", "study.seeds=[1]", "--out",
                          d), d, proc.pid)
    (d / "results.json").write_text("{}")
    refused_by_holder(cli("metrics", d), d, proc.pid)
    assert not (d / "beam.xdmf").exists() and not (d / "network.geom.json").exists()


def test_a_directory_inside_a_held_one_is_refused(holder):
    d, proc = holder
    p = cli("run", SCENES / "cantilever.toml", "--out", d / "seed_1")
    refused_by_holder(p, d, proc.pid)
    assert "inside" in p.stderr and not (d / "seed_1" / "results.json").exists()


def test_a_lock_left_by_a_killed_process_is_taken_over_with_a_note(holder):
    d, proc = holder
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert json.loads((d / LOCK_NAME).read_text())["pid"] == proc.pid   # left behind
    p = cli("run", SCENES / "cantilever.toml", "--set", "output.xdmf=false", "--out", d)
    assert p.returncode == 0, p.stderr
    note = [line for line in p.stderr.splitlines() if "took over" in line]
    assert len(note) == 1 and "holder-command" in note[0] and f"pid {proc.pid}" in note[0]
    assert "no longer running" in note[0]
    assert (d / LOCK_NAME).read_text() == ""              # released when the run ended
    with OutputLock(d) as lock:                            # a clean release leaves no record
        assert lock.taken_over is None


def test_in_one_process_a_held_directory_raises_and_is_free_again_after(tmp_path):
    with OutputLock(tmp_path, "first"):
        with pytest.raises(DirectoryLocked, match="first"):
            with OutputLock(tmp_path, "second"):
                pass
    with OutputLock(tmp_path, "third") as lock:
        assert lock.taken_over is None


def test_two_runs_started_together_on_one_directory(tmp_path):
    out = tmp_path / "shared"
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / "paper.toml"),
            "--set", "network.domain_size=12", "--set", "load.levels=[0.2, 0.4]", "--set",
            "output.xdmf=false", "--out", str(out)]
    first = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    t0 = time.monotonic()              # the second starts once the first holds the directory
    while not ((out / LOCK_NAME).exists() and (out / LOCK_NAME).read_text()):
        assert first.poll() is None and time.monotonic() - t0 < 120
        time.sleep(0.01)
    second = subprocess.run(args, cwd=ROOT, capture_output=True, text=True)
    assert first.wait() == 0, first.communicate()[1][-2000:]
    assert second.returncode == 2 and len(second.stderr.strip().splitlines()) == 1
    assert "in use by" in second.stderr and str(out) in second.stderr
    assert f"pid {first.pid}" in second.stderr and "Traceback" not in second.stderr
    assert not list(out.rglob("*.tmp*"))
    done = json.loads((out / "results.json").read_text())
    assert len(done["invocations"]) == 1 and done["error"] is None
