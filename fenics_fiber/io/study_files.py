"""The one reader of a study directory (DIR/study.json and DIR/seed_N/) and of a sweep
directory (DIR/sweep.json and a study directory per variant), verified.

A study directory is written by `fenics-fiber study`: study.json (format STUDY_FORMAT, with a
checksum) and one run directory per seed; a sweep directory by `fenics-fiber sweep`.
Everything that reads a study (figures, the
reproduction tables, the benchmarks) reads it here, so a damaged, foreign or empty study is
refused in one place with one line naming the file.
"""
from __future__ import annotations

from pathlib import Path

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.files import DamagedFile, read_json

STUDY_FORMAT = "fenics_fiber.study/1"
SWEEP_FORMAT = "fenics_fiber.sweep/1"


class StudyError(FenicsFiberError, RuntimeError):
    """A directory that is not a usable study; str() is one line naming it."""


def read_study(study_dir: Path, need_seeds: bool = True) -> dict:
    """study.json of study_dir, verified; need_seeds: refuse a study with no finished seed."""
    d = Path(study_dir)
    if not d.is_dir():
        raise StudyError(f"{d}: not a directory (give the --out directory of "
                         "`fenics-fiber study`)")
    path = d / "study.json"
    if not path.exists():
        what = "a single run's directory" if (d / "results.json").exists() else "no study"
        raise StudyError(f"{d}: has no study.json ({what}; give the --out directory of "
                         "`fenics-fiber study`)")
    doc = read_json(path, "study summary")
    if doc.get("format") != STUDY_FORMAT:
        raise DamagedFile(path, f"not a {STUDY_FORMAT} file")
    if need_seeds and not doc.get("completed_seeds"):
        raise StudyError(f"{path}: no seed of this study has finished; nothing to draw "
                         "(run `fenics-fiber study` to completion first)")
    return doc


class Study:
    """A study directory read back, verified: `document` is study.json; `seeds` the seeds it
    lists, `completed_seeds` those finished; `run(seed)` one seed's Run (verified)."""

    def __init__(self, study_dir: str | Path):
        """Read DIR/study.json (StudyError or DamagedFile, one line, if it is not a study)."""
        self.directory = Path(study_dir)
        self.document = read_study(self.directory, need_seeds=False)
        self.seeds = sorted(int(s) for s in self.document["seeds"])
        self.completed_seeds = list(self.document["completed_seeds"])

    def run(self, seed: int):
        """Seed `seed`'s run directory as a Run (see fenics_fiber.io.run_files)."""
        from fenics_fiber.io.run_files import Run
        if seed not in self.seeds:
            raise StudyError(f"{self.directory}: has no seed {seed} (seeds: "
                             f"{', '.join(map(str, self.seeds))})")
        return Run(self.directory / f"seed_{seed}")

    def __repr__(self) -> str:
        return (f"Study({str(self.directory)!r}, {len(self.completed_seeds)} of "
                f"{len(self.seeds)} seeds complete)")


def open_study(study_dir: str | Path) -> Study:
    """A finished (or partly finished) study directory read back and verified."""
    return Study(study_dir)


def seed_dirs(study_dir: Path) -> list[Path]:
    """The seed_N run directories of a study directory."""
    return sorted(p for p in Path(study_dir).glob("seed_*") if p.is_dir())


def check_study_dir(study_dir: Path, seeds: list[int]):
    """Refuse --metrics-only where no seed of `seeds` has a run directory with results."""
    d = Path(study_dir)
    if any((d / f"seed_{s}" / "results.json").exists() for s in seeds):
        return
    what = "a single run's directory" if (d / "results.json").exists() else \
        "no run of these seeds"
    raise StudyError(f"{d}: holds {what}; --metrics-only recomputes the metrics of seeds "
                     "that `fenics-fiber study` has run there")


def read_sweep(sweep_dir: Path) -> dict:
    """sweep.json of sweep_dir, verified."""
    d = Path(sweep_dir)
    path = d / "sweep.json"
    if not path.exists():
        raise StudyError(f"{d}: has no sweep.json (give the --out directory of "
                         "`fenics-fiber sweep`)")
    doc = read_json(path, "sweep summary")
    if doc.get("format") != SWEEP_FORMAT:
        raise DamagedFile(path, f"not a {SWEEP_FORMAT} file")
    return doc


class Sweep:
    """A sweep directory read back, verified: `document` is sweep.json; `variants` the
    variants' names (their directories), `values(name)` a variant's varied values and
    `study(name)` its Study."""

    def __init__(self, sweep_dir: str | Path):
        """Read DIR/sweep.json (StudyError or DamagedFile, one line, if it is not a sweep)."""
        self.directory = Path(sweep_dir)
        self.document = read_sweep(self.directory)
        self._variants = {v["name"]: v for v in self.document["variants"]}
        self.variants = list(self._variants)

    def values(self, name: str) -> dict:
        """The varied keys' values of variant `name`."""
        return dict(self._entry(name)["values"])

    def study(self, name: str) -> Study:
        """Variant `name`'s study directory, read back."""
        return Study(self.directory / self._entry(name)["directory"])

    def _entry(self, name: str) -> dict:
        if name not in self._variants:
            raise StudyError(f"{self.directory}: has no variant {name} (variants: "
                             f"{', '.join(self.variants)})")
        return self._variants[name]

    def __repr__(self) -> str:
        return f"Sweep({str(self.directory)!r}, {len(self.variants)} variants)"


def open_sweep(sweep_dir: str | Path) -> Sweep:
    """A sweep directory read back and verified."""
    return Sweep(sweep_dir)
