"""Shared helpers: run a scene in-process, compare two runs' states, and say which dolfinx this
run covers."""
from __future__ import annotations

import logging
import os
from pathlib import Path

# the environment before this process became an MPI singleton (child mpirun needs it clean)
ENV_BEFORE_MPI = dict(os.environ)

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


def pytest_report_header(config):
    import dolfinx
    release = Path("/etc/debian_version").read_text().strip()
    return f"fenics_fiber suite on dolfinx {dolfinx.__version__} (Debian {release})"


@pytest.fixture(autouse=True, scope="session")
def _quiet_logs():
    logging.getLogger().setLevel(logging.WARNING)
    import dolfinx.log
    dolfinx.log.set_log_level(dolfinx.log.LogLevel.ERROR)


@pytest.fixture
def run_scene(tmp_path):
    """run_scene('cantilever', 'load.alpha=10', ...) -> results dict (in-process)."""
    from fenics_fiber import load_scene
    from fenics_fiber.experiment import single_beam

    def run(name: str, *overrides: str, xdmf: bool | None = False):
        """xdmf None: the scene's own output setting."""
        output = [] if xdmf is None else [f"output.xdmf={'true' if xdmf else 'false'}"]
        scene = load_scene(SCENES / f"{name}.toml", list(overrides) + output)
        out = tmp_path / name
        out.mkdir(exist_ok=True)
        result = single_beam.run(scene, out)
        result["out"] = out
        return result
    return run


def cli_in_process(*args, cwd=ROOT):
    """`fenics-fiber ARGS` in this process (cli.main), as a CompletedProcess: its exit status
    and what it printed on stdout and stderr. For refusals, which end before anything is
    solved; the subprocess smoke tests keep the no-traceback guarantee of a real process."""
    import contextlib
    import io
    import subprocess
    from fenics_fiber.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as stop:          # argparse's usage errors
            code = stop.code
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def mpirun(ranks: int) -> list[str]:
    """The launcher of a test's MPI run: `mpirun --oversubscribe -n RANKS` (as root too when
    this runs as root). Its children want the environment from before this process became an
    MPI singleton: ENV_BEFORE_MPI."""
    import shutil
    return [shutil.which("mpirun") or "mpirun", "--oversubscribe", "-n", str(ranks)] + \
        (["--allow-run-as-root"] if os.geteuid() == 0 else [])


def run_cli(scene_name: str, out, sets) -> dict:
    """`fenics-fiber run scenes/<scene_name>.toml --set S ... --out out` in this process
    (cli_in_process: the command's own code, without a new interpreter's ~2 s of imports),
    asserting exit 0; returns its results.json."""
    import json
    p = cli_in_process("run", SCENES / f"{scene_name}.toml",
                       *sum((["--set", s] for s in sets), []), "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads((Path(out) / "results.json").read_text())


# What two runs must share (docs/reliability.md, "Reproducibility"). One code path on one
# machine (a rerun, a resume, a branch recomputed from its files, a saved network) is
# bitwise: compare with ==.
# Two code paths that compute the same numbers with other kernels or in another order (the
# elastic model against one with a mechanism out of reach) agree to round-off, on any CPU:
ROUNDOFF = 1e-12        # states, energies, displacements, metrics: of the largest in the run
EIGEN_REL = 1e-8        # the lowest eigenvalue (SLEPc to 1e-12 on a tangent that differs at
                        # round-off; the lowest is ~1e-6 of the largest)
NOISE = 1e-12           # residual and Newton-correction norms: round-off noise, absolute
DISCRETE = {"negative_eigenvalues", "eps_r", "time", "phase", "level", "flagged", "stable",
            "links", "links_formed", "links_broken", "how"}


def assert_same_to_roundoff(a: list[dict], b: list[dict], keys, a_dir=None, b_dir=None):
    """Two runs' states agree to round-off: discrete entries exactly, the round-off noise
    (residual, newton_correction) below NOISE, min_eigenvalue to EIGEN_REL, every other value
    and (with the directories) the saved fields w to ROUNDOFF of its largest magnitude."""
    import numpy as np
    assert len(a) == len(b)
    for key in keys:
        x = np.array([s[key] for s in a], dtype=object)
        y = np.array([s[key] for s in b], dtype=object)
        if key in DISCRETE:
            assert list(x) == list(y), key
            continue
        assert [v is None for v in x] == [v is None for v in y], key
        x, y = (np.array([np.nan if v is None else v for v in z], float) for z in (x, y))
        if np.isnan(x).all():
            continue
        x, y = np.nan_to_num(x), np.nan_to_num(y)
        if key in ("residual", "newton_correction"):
            assert np.all(np.abs(x - y) <= NOISE), key
        elif key == "min_eigenvalue":
            assert np.all(np.abs(x - y) <= EIGEN_REL * np.abs(x) + NOISE), key
        else:
            assert np.all(np.abs(x - y) <= ROUNDOFF * np.abs(x).max()), key
    if a_dir is not None:
        for s, t in zip(a, b):
            w, v = (np.load(Path(d) / r["state_file"])["w"] for d, r in ((a_dir, s), (b_dir, t)))
            assert w.shape == v.shape and np.abs(w - v).max() <= ROUNDOFF * np.abs(w).max()
