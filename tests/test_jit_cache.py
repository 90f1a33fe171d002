"""The JIT cache's unfinished entries (a process killed mid-compile): removed, so the next run
compiles instead of timing out; kept while another process may be compiling them."""
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import ENV_BEFORE_MPI, ROOT

from fenics_fiber import jit_cache

pytestmark = pytest.mark.faults

SETUP = """
import signal, sys
import numpy as np
import ufl
from mpi4py import MPI
from fenics_fiber import compat
mesh = compat.line_mesh(MPI.COMM_SELF, np.array([[0., 0.], [1., 0.]]), np.array([[0, 1]]))
V = compat.function_space(mesh, "Lagrange", 1)
u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
def new_form():         # a form no cache has seen: its constant is the first argument
    compat.form((1 + float(sys.argv[1])) * ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx)
"""
COMPILE = SETUP + "new_form()\n"
INTERRUPTED = SETUP + """
def stop(signum, frame):
    raise KeyboardInterrupt
signal.signal(signal.SIGALRM, stop)
signal.setitimer(signal.ITIMER_REAL, 0.02)      # well inside the compile (0.2-0.3 s)
try:
    new_form()
except KeyboardInterrupt:
    print("interrupted")
new_form()
print("compiled again")
"""


def python(code, cache, *args, **kw):
    env = dict(ENV_BEFORE_MPI, XDG_CACHE_HOME=str(cache), PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", code, *map(str, args)], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def entries(cache):
    (cache / "libffcx_forms_done.c").write_text("")
    (cache / "libffcx_forms_done.c.cached").write_text("")
    (cache / "libffcx_forms_left.c").write_text("")


def test_alone_every_unfinished_entry_is_removed(tmp_path):
    entries(tmp_path)
    lines = []
    assert jit_cache.hold(tmp_path, lines.append) == [tmp_path / "libffcx_forms_left.c"]
    assert (tmp_path / "libffcx_forms_done.c").exists()
    assert lines == [f"fenics-fiber: removed 1 unfinished JIT compile left by an interrupted "
                     f"process in {tmp_path}"]
    assert jit_cache.hold(tmp_path, lines.append) == []          # once per process


def test_beside_another_process_only_old_entries_are_removed(tmp_path):
    other = python("import sys, time; from fenics_fiber import jit_cache; "
                   "jit_cache.hold(sys.argv[1]); print('held', flush=True); time.sleep(60)",
                   tmp_path / "elsewhere", tmp_path)
    try:
        assert other.stdout.readline() == "held\n"
        entries(tmp_path)
        old = tmp_path / "libffcx_forms_old.c"
        old.write_text("")
        os.utime(old, (time.time() - 2 * jit_cache.STALE_S,) * 2)
        assert jit_cache.hold(tmp_path, lambda line: None) == [old]
        assert (tmp_path / "libffcx_forms_left.c").exists()
    finally:
        other.kill()
        other.wait()


def test_a_compile_killed_midway_then_the_same_compile(tmp_path):
    cache = tmp_path / "cache"
    value = time.time_ns() % 10**9          # a form no cache has seen
    proc = python(COMPILE, cache, value, start_new_session=True)
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < 120 and \
            not jit_cache.unfinished(cache / "fenics_fiber" / "jit"):
        time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    left = jit_cache.unfinished(cache / "fenics_fiber" / "jit")
    assert left, "the compile ended before it could be interrupted"
    again = python(COMPILE, cache, value)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err[-2000:]
    assert "fenics-fiber: removed 1 unfinished JIT compile" in err
    assert not jit_cache.unfinished(cache / "fenics_fiber" / "jit")


def test_an_interrupt_during_a_compile_waits_for_its_end(tmp_path):
    # in one process (a notebook, the fuzzing's time limit): the interrupt comes right after
    # the compile, whose entry is finished, so the same process compiles that form again
    cache = tmp_path / "cache"
    p = python(INTERRUPTED, cache, time.time_ns() % 10**9)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err[-2000:]
    assert out.splitlines() == ["interrupted", "compiled again"]
    assert not jit_cache.unfinished(cache / "fenics_fiber" / "jit")
