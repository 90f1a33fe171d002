"""The Python interface: load a scene, run it, read a run back; a study, a sweep, figures.
The command line is a thin layer over these functions; one recipe makes a run
(experiment.run_recipe.execute), for the command line, the study and `run` alike.

    import fenics_fiber as ff
    scene = ff.load_scene("scenes/cantilever.toml", {"load.alpha": 3})
    r = ff.run(scene, "out/x")
    r.states[-1].energy, ff.open_run("out/x").states == r.states
"""
from __future__ import annotations

import sys
from contextlib import ExitStack, contextmanager
from pathlib import Path

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.experiment.run_recipe import execute, quiet
from fenics_fiber.experiment.tasks import wait_for_all
from fenics_fiber.io.lock import OutputLock
from fenics_fiber.io.run_files import Run, open_run
from fenics_fiber.io.study_files import Study, Sweep, open_study, open_sweep, read_study
from fenics_fiber.scene import SceneError
from fenics_fiber.typed_scene import Scene


class OutputError(FenicsFiberError, RuntimeError):
    """The output directory cannot be used; str() is one line naming it."""


class RanksError(FenicsFiberError, RuntimeError):
    """A command started on more MPI ranks than it can use; str() is one line."""


class RankStopped(FenicsFiberError, RuntimeError):
    """Raised on the other ranks when rank 0 refused the work (rank 0 raises, and reports,
    the error itself); str() is rank 0's line."""


def load_scene(path: str | Path, overrides=()) -> Scene:
    """A scene file, validated, with overrides: a dict {"load.alpha": 3} or "key=value"
    strings (TOML values, as `--set`). SceneError (one line naming the key) on bad input."""
    return Scene.from_file(path, overrides)


def output_dir(out: str | Path) -> Path:
    """`out` as a writable directory (made if missing), or OutputError naming it."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise OutputError(f"--out {out}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".fenics_fiber_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise OutputError(f"--out {out}: cannot write there ({err.strerror})") from None
    return path


@contextmanager
def holding(directory: Path):
    """Hold `directory` for this writer (io.lock): DirectoryLocked when another process
    writes it. Taking over the lock of a process that died is said on stderr."""
    with OutputLock(directory) as lock:
        if lock.taken_over:
            _stderr(f"fenics-fiber: note: {directory}: took over the lock left by "
                    f"{lock.taken_over}, which is no longer running")
        yield


def run(scene: Scene | str | Path, out: str | Path, *, comm=None, progress=None,
        step_progress=None) -> Run:
    """Run a scene into `out` (results.json, states, XDMF; a network run also metrics.json)
    and return it read back. A rerun into the same directory resumes and reuses finished
    branches. progress(line): each branch of a network run; step_progress(line): each
    accepted state. A run that could not pass a load level is still returned, with
    `run.error` set and every converged state kept. comm (default COMM_WORLD): a network's
    recoveries are spread over its ranks (the same numbers as on one rank); a single beam
    needs one rank. Every rank returns the run."""
    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    from mpi4py import MPI
    comm = comm if comm is not None else MPI.COMM_WORLD
    if comm.size > 1 and scene.geometry.type != "network":
        raise RanksError(f"a single beam is solved on one MPI rank, not {comm.size}; run it "
                         "without mpirun")
    with ExitStack() as held:       # rank 0 holds the directory; every rank stops on a refusal
        _on_rank0(comm, lambda: held.enter_context(_claimed(scene, out, comm.size)))
        execute(scene, Path(out), comm, progress or (lambda line: None), step_progress)
    wait_for_all(comm)
    return open_run(out)


@contextmanager
def _claimed(scene: Scene, out, ranks: int):
    """`out` made, held, and checked against the memory and disk budget (with a model on
    each of `ranks` ranks)."""
    from fenics_fiber.experiment import budget
    out_dir = output_dir(out)
    with holding(out_dir):
        budget.check(scene, out_dir, parallel=ranks)
        yield


def _on_rank0(comm, check):
    """check() on rank 0; a FenicsFiberError there is raised on rank 0 as it is and on the
    other ranks as RankStopped with the same line, so that every rank stops."""
    problem = None
    if comm.rank == 0:
        try:
            check()
        except FenicsFiberError as err:
            problem = err
    line = comm.bcast(None if problem is None else str(problem), root=0)
    if problem is not None:
        raise problem
    if line is not None:
        raise RankStopped(line)


def study(scene: Scene | str | Path, out: str | Path, *, comm=None, progress=None,
          metrics_only: bool = False) -> Study:
    """The scene's seeds (study.seeds) spread over the ranks of `comm` (default
    COMM_WORLD), each network into out/seed_N, then out/study.json; returns the study read
    back, on every rank. A rerun skips finished seeds; metrics_only: solve nothing, recompute
    the metrics of finished seeds. When the study cannot start, rank 0 raises the one-line
    error and the others RankStopped; a seed that fails is recorded in study.json, the others
    still run."""
    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    if scene.geometry.type != "network":
        raise SceneError("geometry.type", "a study needs geometry.type = 'network'",
                         scene.geometry.type)
    from mpi4py import MPI

    from fenics_fiber.experiment.study import run_study
    comm = comm if comm is not None else MPI.COMM_WORLD
    with ExitStack() as held:      # rank 0 holds the directory for the whole study
        def claim():
            out_dir = output_dir(out)
            held.enter_context(holding(out_dir))
            _check_study(scene, out_dir, comm, metrics_only)
        _on_rank0(comm, claim)
        quiet()
        run_study(scene, Path(out), comm,
                  progress or (lambda line: None), metrics_only)
    wait_for_all(comm)
    return open_study(out)


def _check_study(scene: Scene, out_dir: Path, comm, metrics_only: bool, runs: int = 1):
    """What must hold before a study starts (rank 0): its network files, and the disk and
    memory budget (or, for metrics_only, finished seeds to recompute); `runs` studies of
    its size share the disk (a sweep's variants)."""
    from fenics_fiber import scene as scene_mod
    from fenics_fiber.experiment import budget
    from fenics_fiber.io.study_files import check_study_dir
    resolved, seeds = scene.to_dict(), list(scene.study.seeds)
    scene_mod.check_network_files(resolved, seeds)
    if metrics_only:
        check_study_dir(out_dir, seeds)
    else:
        budget.check(scene, out_dir, runs=runs * len(seeds),
                     parallel=min(comm.size, runs * len(seeds)))


def sweep(scene: Scene | str | Path, vary, out: str | Path, *, comm=None,
          progress=None) -> Sweep:
    """The scene's study for every combination of the varied values, all seeds of all
    variants as one pool of tasks over the ranks of `comm` (default COMM_WORLD): each variant
    into out/<key=value,...>/ (a study directory), then out/sweep.json; returns the sweep
    read back, on every rank. vary: {"mechanisms.formation.capture_distance": [0.01, 0.02]}
    or "key=[v1,v2]" strings (as `--vary`). A rerun reuses finished seeds; new values make
    only the new variants."""
    from mpi4py import MPI

    from fenics_fiber.experiment.sweep import check_vary, parse_vary, run_sweep, variants
    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    vary = list(vary.items()) if isinstance(vary, dict) else [parse_vary(t) for t in vary]
    vary = [(k, list(v) if isinstance(v, (list, tuple)) else [v]) for k, v in vary]
    check_vary(scene, vary)
    made = variants(scene, vary)            # every variant valid before anything is claimed
    comm = comm if comm is not None else MPI.COMM_WORLD
    with ExitStack() as held:
        def claim():
            out_dir = output_dir(out)
            held.enter_context(holding(out_dir))
            for _, variant in made:
                _check_study(variant, out_dir, comm, False, runs=len(made))
        _on_rank0(comm, claim)
        quiet()
        run_sweep(scene, vary, Path(out), comm, progress or (lambda line: None))
    wait_for_all(comm)
    return open_sweep(out)


def figures(study_dir: str | Path) -> list[Path]:
    """The figures of a finished study (the paper's), or of a sweep (each metric against
    each varied key), as PNG + PDF in DIR/figures; nothing is re-solved; returns the files
    written."""
    path = Path(study_dir)
    if (path / "sweep.json").exists():
        from fenics_fiber.analysis.sweep_figures import draw_sweep
        open_sweep(path)            # verified before the lock is taken
        with holding(path):
            return draw_sweep(path)
    from fenics_fiber.analysis.figures import draw_all
    read_study(path)        # a directory that is not a study (or has no seed) gets no lock
    with holding(path):
        return draw_all(path)


def movie(run_dir: str | Path, out: str | Path | None = None, *, level: float | None = None,
          fps: int = 8, window: float = 5.0) -> Path:
    """An animated GIF of a finished network run: the contraction to `level` (default the
    highest recovered) and the recovery from it, one frame per saved state, fibers coloured
    by axial force (analysis/movie.py); default RUN/movie_<level>.gif. Returns its path."""
    from fenics_fiber.analysis.movie import write_movie
    run = Run(run_dir)          # verified before the lock is taken
    with holding(run.directory):
        return write_movie(run, out, level=level, fps=fps, window=window)


def _stderr(line: str):
    print(line, file=sys.stderr, flush=True)
