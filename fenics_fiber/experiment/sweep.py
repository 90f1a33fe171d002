"""A sweep: a network scene's study for every combination of varied keys, as one pool of tasks.

`fenics-fiber sweep SCENE --vary KEY=[v1,v2,...] [--vary ...] --out DIR`: the product of the
varied values makes the variants; each variant is a study (its seeds, study.seeds) in
DIR/<variant name>/ (a study directory: `figures` and `open_study` read it), and every seed of
every variant is one task that the next free rank takes (experiment.study.run_studies). Rank 0
then writes DIR/sweep.json (format io.study_files.SWEEP_FORMAT): the varied keys and, per
variant, its values,
directory, seeds and study levels. A rerun reuses every finished seed; a sweep extended by new
values computes only the new variants.
"""
from __future__ import annotations

import itertools
import json
from pathlib import Path

from mpi4py import MPI

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.experiment.study import StudySpec, run_studies
from fenics_fiber.io.files import write_json
from fenics_fiber.io.study_files import SWEEP_FORMAT
from fenics_fiber.scene import SceneError, parse_override
from fenics_fiber.typed_scene import Scene

class SweepError(FenicsFiberError, ValueError):
    """A --vary that cannot make variants; str() is one line naming it."""


def parse_vary(text: str) -> tuple[str, list]:
    """'section.key=[v1, v2, ...]' (TOML values) as (key, values); a single value is a list
    of one. The values must differ."""
    key, values = parse_override(text)
    values = values if isinstance(values, list) else [values]
    if not values:
        raise SweepError(f"--vary {text}: give at least one value")
    if len({json.dumps(v) for v in values}) < len(values):
        raise SweepError(f"--vary {text}: a value is given twice")
    return key, values


def variant_name(values: dict) -> str:
    """A variant's directory name: key=value pairs joined by ',' (values in TOML/JSON
    spelling, strings bare; '/' becomes '_')."""
    def spelled(v):
        return v if isinstance(v, str) else json.dumps(v, separators=(",", ":"))
    return ",".join(f"{k}={spelled(v)}".replace("/", "_") for k, v in values.items())


def variants(scene: Scene, vary: list[tuple[str, list]]) -> list[tuple[dict, Scene]]:
    """Every combination of the varied values (the first key slowest), each as (values,
    its validated scene): SceneError names the key of a value the scene refuses."""
    keys = [k for k, _ in vary]
    if len(set(keys)) < len(keys):
        raise SweepError(f"--vary {next(k for k in keys if keys.count(k) > 1)}: given twice")
    if "network.seed" in keys:
        raise SweepError("--vary network.seed: the seeds are study.seeds (every variant "
                         "runs all of them)")
    out = []
    for combo in itertools.product(*(vals for _, vals in vary)):
        values = dict(zip(keys, combo))
        out.append((values, scene.replace(**values)))
    return out


def run_sweep(scene: Scene, vary: list[tuple[str, list]], out: Path, comm=MPI.COMM_WORLD,
              progress=print) -> dict | None:
    """Every variant's study in out/<variant name>/ as one pool of tasks, then (rank 0)
    out/sweep.json; returns its content on rank 0, None on the other ranks."""
    out = Path(out)
    made = variants(scene, vary)
    specs = [StudySpec(v, out / variant_name(values)) for values, v in made]
    docs = run_studies(specs, comm, progress)
    if docs is None:
        return None
    doc = {"format": SWEEP_FORMAT, "scene": scene.to_dict(),
           "vary": [{"key": k, "values": vals} for k, vals in vary],
           "seeds": list(scene.study.seeds),
           "variants": [{"name": spec.out.name, "values": values,
                         "directory": spec.out.name,
                         "seeds": study["seeds"], "completed_seeds": study["completed_seeds"],
                         "levels": study["levels"]}
                        for (values, _), spec, study in zip(made, specs, docs)],
           "timing": {"wall_s": docs[0]["invocations"][-1]["wall_s"], "ranks": comm.size,
                      "tasks": sum(len(spec.scene.study.seeds) for spec in specs)}}
    write_json(out / "sweep.json", doc)
    return doc


def check_vary(scene: Scene, vary: list[tuple[str, list]]):
    """Refuse a sweep of a scene that is not a network's, or with no key varied."""
    if scene.geometry.type != "network":
        raise SceneError("geometry.type", "a sweep needs geometry.type = 'network'",
                         scene.geometry.type)
    if not vary:
        raise SweepError("a sweep needs at least one --vary KEY=[v1,v2,...]")
