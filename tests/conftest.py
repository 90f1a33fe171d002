"""Shared helpers: run a scene in-process and say which dolfinx this run covers."""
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
    from fenics_fiber import scene
    from fenics_fiber.experiment import single_beam

    def run(name: str, *overrides: str, xdmf: bool | None = False):
        """xdmf None: the scene's own output setting."""
        output = [] if xdmf is None else [f"output.xdmf={'true' if xdmf else 'false'}"]
        resolved = scene.load(SCENES / f"{name}.toml", list(overrides) + output)
        out = tmp_path / name
        out.mkdir(exist_ok=True)
        result = single_beam.run(resolved, out)
        result["out"] = out
        return result
    return run


def run_cli(scene_name: str, out, sets) -> dict:
    """`fenics-fiber run scenes/<scene_name>.toml --set S ... --out out` in a subprocess,
    asserting exit 0; returns its results.json."""
    import json
    import subprocess
    import sys
    args = [sys.executable, "-m", "fenics_fiber.cli", "run", str(SCENES / f"{scene_name}.toml"),
            *sum((["--set", s] for s in sets), []), "--out", str(out)]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads((Path(out) / "results.json").read_text())
