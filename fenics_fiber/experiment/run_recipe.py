"""The one recipe of a run, shared by `fenics_fiber.run`, the command line and the study:
check the disk and memory budget, solve, write results.json and (networks) metrics.json."""
from __future__ import annotations

import resource
import time
from pathlib import Path

from fenics_fiber.typed_scene import Scene


def execute(scene: Scene, out_dir: Path, comm, progress, step_progress=None) -> dict | None:
    """The one recipe of a run (the caller holds `out_dir` and has checked the budget):
    solve, write results.json, and for a network its metrics.json; returns results.json's
    content. On several ranks (a network's branches as tasks) every rank solves and rank 0
    writes; the others return None."""
    quiet()
    t0 = time.perf_counter()
    if scene.geometry.type == "network":
        from fenics_fiber.experiment import network_program
        result = network_program.run(scene, out_dir, comm, progress=progress,
                                     step_progress=step_progress)
        if comm.size > 1:                # rank 0 writes results.json, every rank the metrics
            return _write_on_ranks(scene, out_dir, result, t0, comm)
        if result is None:
            return None
    else:
        from fenics_fiber.experiment import single_beam
        result = single_beam.run(scene, out_dir, comm)
    return write_outputs(scene, out_dir, result, time.perf_counter() - t0)


def _write_on_ranks(scene: Scene, out_dir: Path, result: dict | None, t0: float, comm):
    """results.json by rank 0, then metrics.json with its levels shared over the ranks
    (collective); rank 0 returns results.json's content, the others None."""
    doc, failure = None, None
    if comm.rank == 0:
        try:
            doc = write_outputs(scene, out_dir, result, time.perf_counter() - t0,
                                metrics=False)
        except BaseException as err:     # every rank must leave the collective below
            failure = err
    if not comm.bcast(failure is None, root=0):
        if failure is not None:
            raise failure
        return None
    from fenics_fiber.analysis.run_metrics import evaluate_run
    evaluate_run(out_dir, comm)
    return doc


def write_outputs(scene: Scene, out_dir: Path, result: dict, wall: float,
                  metrics: bool = True) -> dict:
    """results.json of a solved run (its wall time `wall` [s]) and, for a network and if
    `metrics`, its metrics.json; returns results.json's content."""
    from fenics_fiber.io.files import write_json
    from fenics_fiber.io.results import results_document
    resolved = scene.to_dict()
    doc = results_document(resolved, scene.file, list(scene.overrides), result, wall)
    # this process's peak so far (in a study rank: the largest of the seeds it has run)
    doc["timing"]["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    doc = write_json(out_dir / "results.json", doc)
    if metrics and scene.geometry.type == "network":
        from fenics_fiber.analysis.run_metrics import evaluate_run
        evaluate_run(out_dir)
    return doc


def quiet():
    """Silence the JIT's INFO chatter and dolfinx's C++ warnings: failures are reported by us."""
    import logging
    # setuptools (run by the JIT) resets the root level while compiling: filter instead
    logging.getLogger().addFilter(lambda record: record.levelno >= logging.WARNING)
    import dolfinx.log
    dolfinx.log.set_log_level(dolfinx.log.LogLevel.ERROR)
    from fenics_fiber.io.xdmf import silence_hdf5_errors
    silence_hdf5_errors()
