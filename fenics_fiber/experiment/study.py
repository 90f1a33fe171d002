"""The ensemble: seeds x levels of the paper's experiment, spread over MPI ranks.

`mpirun -n K fenics-fiber study SCENE --out DIR`: each seed is a task that the next free rank
takes (experiment.tasks, the longest expected first), each network on its own communicator
(MPI.COMM_SELF) into DIR/seed_N/ (results.json,
metrics.json, states/); then rank 0 writes DIR/study.json, the mean and standard error over
seeds of every metric (format STUDY_FORMAT, described in docs/metrics.md). A rerun skips
finished seeds and, inside an unfinished one, finished branches; a seed that fails is reported
in study.json and the others still run. Serial and parallel runs compute the same numbers
(each network's run is independent of which rank solves it).
"""
from __future__ import annotations

import resource
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fenics_fiber.analysis.run_metrics import evaluate_run
from fenics_fiber.experiment.budget import expected_seconds
from fenics_fiber.experiment.network_program import parallel_branches
from fenics_fiber.experiment.run_recipe import execute
from fenics_fiber.experiment.tasks import Task, run_tasks, wait_for_all
from fenics_fiber.io.files import DamagedFile, read_json, verify, write_json
from fenics_fiber.io.study_files import STUDY_FORMAT
from fenics_fiber.typed_scene import Scene


def unfinished(run_dir: Path, scene: Scene, metrics: bool = True) -> str | None:
    """Why a seed is not finished, or None when it is: its results (the same run: identity
    and levels, no error), its saved states and (if `metrics`) its metrics.json are on disk
    and verify."""
    try:
        doc = read_json(run_dir / "results.json", "results")
        if doc.get("identity") != scene.identity() or \
                doc["scene"]["load"]["levels"] != list(scene.load.levels):
            return "its results are of another scene or other levels"
        if doc.get("error") is not None:
            return f"its run stopped: {doc['error']['message']}"
        verify(run_dir / "fibers.npz", doc["files"]["fibers.npz"], "fiber geometry")
        for st in doc["states"]:
            verify(run_dir / st["state_file"], st["state_sha256"], "state")
        if metrics:
            read_json(run_dir / "metrics.json", "metrics")
    except DamagedFile as err:
        return str(err)
    return None


def run_one(scene: Scene, run_dir: Path, progress, metrics_only: bool = False) -> dict:
    """One network's program and its metrics; returns {"seed", "status", ...}.
    metrics_only: recompute metrics.json from the saved states of a finished seed."""
    seed = scene.network.seed
    if metrics_only:
        why = unfinished(run_dir, scene, metrics=False)
        if why is not None:
            (run_dir / "metrics.json").unlink(missing_ok=True)    # never keep stale metrics
            progress(f"seed {seed}: not finished ({why}); no metrics")
            return {"seed": seed, "status": "not_run", "error": {"message": why}}
        evaluate_run(run_dir)
        progress(f"seed {seed}: finished earlier, metrics recomputed")
        return {"seed": seed, "status": "complete", "skipped": True}
    if unfinished(run_dir, scene) is None:
        progress(f"seed {seed}: finished earlier, skipped")
        return {"seed": seed, "status": "complete", "skipped": True}
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = execute(scene, run_dir, MPI.COMM_SELF,
                     lambda line: progress(f"seed {seed}: {line.strip()}"))
    status = "failed" if result["error"] else "complete"
    progress(f"seed {seed}: {status} in {time.perf_counter() - t0:.1f} s")
    return {"seed": seed, "status": status, "error": result["error"]}


@dataclass(frozen=True)
class StudySpec:
    """One study of a pool: its scene (seeds in study.seeds; its file and overrides are the
    provenance) and its directory."""
    scene: Scene
    out: Path


def run_study(scene: Scene, out: Path, comm=MPI.COMM_WORLD, progress=print,
              metrics_only: bool = False) -> dict | None:
    """Run this rank's seeds, then (rank 0) aggregate; returns study.json's content on rank 0."""
    docs = run_studies([StudySpec(scene, Path(out))], comm, progress, metrics_only)
    return None if docs is None else docs[0]


def run_studies(studies: list[StudySpec], comm=MPI.COMM_WORLD, progress=print,
                metrics_only: bool = False) -> list[dict] | None:
    """Every seed of every study as one pool of tasks over the ranks of `comm` (the next free
    rank takes the longest expected next), then (rank 0) each study's study.json; returns
    their contents on rank 0, None on the others. On several ranks, seeds whose program is a
    contraction and independent recoveries are split into their branches (branch_pool),
    the others are one task each."""
    rank, size = comm.rank, comm.size
    if rank == 0:
        for st in studies:
            st.out.mkdir(parents=True, exist_ok=True)
    wait_for_all(comm)
    t0 = time.perf_counter()
    named = {f"{i}/seed_{seed}": (i, seed) for i, st in enumerate(studies)
             for seed in st.scene.study.seeds}
    label = (lambda i: "") if len(studies) == 1 else (lambda i: f"{studies[i].out.name}: ")

    def one(task):
        i, seed = named[task.name]
        st = studies[i]
        say = lambda line: progress(f"[rank {rank}] {label(i)}{line}")   # noqa: E731
        try:
            return i, run_one(st.scene.for_seed(seed), st.out / f"seed_{seed}", say,
                              metrics_only)
        except Exception as err:    # noqa: BLE001 - one seed's crash must not stop the others
            say(f"seed {seed}: FAILED: {err}")
            return i, {"seed": seed, "status": "failed",
                       "error": {"message": f"{type(err).__name__}: {err}",
                                 "traceback": traceback.format_exc()}}
    def tally(line):
        progress(f"[rank {rank}] {line}")
    if size > 1 and not metrics_only and all(parallel_branches(st.scene) for st in studies):
        mine = _pooled(studies, named, comm, progress, label, tally)
    else:
        tasks = [Task(name, _expected_cost(studies[i].out, studies[i].scene, seed))
                 for name, (i, seed) in named.items()]
        mine = [r for _, r in run_tasks(comm, tasks, one, tally)]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024       # KiB -> MiB
    reports = comm.gather({"rank": rank, "seeds": mine, "wall_s": time.perf_counter() - t0,
                           "peak_rss_mib": peak}, root=0)
    if rank != 0:
        return None
    return [_write_study(st, [r for rep in reports for k, r in rep["seeds"] if k == i],
                         reports, size) for i, st in enumerate(studies)]


def _pooled(studies: list[StudySpec], named: dict, comm, progress, label, tally) -> list:
    """The unfinished seeds' branches as one pool of tasks (experiment.branch_pool); returns
    (study index, seed report) of the seeds this rank finished (rank 0: also the seeds
    finished earlier)."""
    from fenics_fiber.experiment.branch_pool import Network, run_networks
    rank, nets, keys, mine = comm.rank, [], [], []
    # which seeds are finished: verified once (rank 0), the same answer on every rank
    done = comm.bcast([unfinished(studies[i].out / f"seed_{seed}",
                                  studies[i].scene.for_seed(seed)) is None
                       for i, seed in named.values()] if rank == 0 else None, root=0)
    for (i, seed), finished in zip(named.values(), done):
        st = studies[i]
        scene, run_dir = st.scene.for_seed(seed), st.out / f"seed_{seed}"

        def say(line, i=i, seed=seed):
            progress(f"[rank {rank}] {label(i)}seed {seed}: {line.strip()}")
        if finished:
            if rank == 0:
                say("finished earlier, skipped")
                mine.append((i, {"seed": seed, "status": "complete", "skipped": True}))
            continue
        if rank == 0:
            run_dir.mkdir(parents=True, exist_ok=True)
        nets.append(Network(scene, run_dir, say))
        keys.append((i, seed))
    wait_for_all(comm)                  # every run directory exists
    return mine + [(keys[k][0], {"seed": keys[k][1], **report})
                   for k, report in run_networks(nets, comm, tally)]


def _write_study(st: StudySpec, seeds: list, reports: list, size: int) -> dict:
    """DIR/study.json of one study from its seeds' results and the ranks' reports."""
    doc = aggregate(st.out, st.scene, seeds)
    this = {"wall_s": max(r["wall_s"] for r in reports), "ranks": size,
            "per_rank_s": [r["wall_s"] for r in reports],
            "peak_rss_mib": max(r["peak_rss_mib"] for r in reports),
            "seeds_run": sorted(s["seed"] for s in seeds if not s.get("skipped"))}
    doc["invocations"] = _earlier_invocations(st.out) + [this]
    doc["timing"] = {"wall_s": sum(i["wall_s"] for i in doc["invocations"]), "ranks": size,
                     "note": "summed over the invocations listed in `invocations` (of a "
                             "sweep: the whole pool's); each seed's own solve time is in "
                             "provenance[seed].timing.total",
                     "peak_rss_mib": max(i["peak_rss_mib"] for i in doc["invocations"])}
    write_json(st.out / "study.json", doc)
    return doc


def _expected_cost(out: Path, scene: Scene, seed: int) -> float:
    """A seed's expected wall time [s]: its last solve's, read from an earlier results.json
    (its time on resume, when only part of it is left, is at most that), else the estimate
    from its size, load marks and mechanisms (budget.expected_seconds)."""
    try:
        return float(read_json(out / f"seed_{seed}" / "results.json", "results")
                     ["timing"]["total"])
    except (DamagedFile, KeyError, TypeError, ValueError):
        return expected_seconds(scene.for_seed(seed))


def _earlier_invocations(out: Path) -> list:
    """The invocations listed by an earlier study.json of this directory (none if it is
    missing or fails its check)."""
    try:
        return read_json(out / "study.json", "study summary").get("invocations", [])
    except DamagedFile:
        return []


def _stat(values: list) -> dict:
    """mean and standard error (ddof 1) over seeds of numbers or equal-length lists; None and
    nan entries are left out (n counts the rest)."""
    arr = np.array([[np.nan if x is None else x for x in v] if isinstance(v, list)
                    else (np.nan if v is None else v) for v in values], dtype=float)
    n = np.sum(np.isfinite(arr), axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # empty bins, single seeds
        mean = np.nanmean(arr, axis=0)
        sem = np.nanstd(arr, axis=0, ddof=1) / np.sqrt(n)
    return {"mean": mean, "sem": sem, "n": n}


def _combine(items: list):
    """Mean/SEM of the numeric leaves of equally shaped per-seed documents."""
    first = items[0]
    if isinstance(first, dict):
        return {k: _combine([it[k] for it in items]) for k in first
                if all(k in it for it in items)}
    if isinstance(first, bool) or first is None and all(it is None for it in items):
        return {"count": sum(bool(it) for it in items)} if isinstance(first, bool) else None
    if isinstance(first, (int, float)) or first is None:
        return _stat(items)
    if isinstance(first, list) and (not first or isinstance(first[0], (int, float))
                                    or first[0] is None):
        if len({len(it) for it in items}) == 1:
            return _stat(items)
    return None


def _recovery_path(rows: list) -> list:
    """Recovery-path metrics averaged over seeds at each eps_r (round to 1e-6)."""
    by_eps = {}
    for row in rows:
        for p in row["recovery_path"]:
            by_eps.setdefault(round(p["eps_r"], 6), []).append(p)
    return [{"eps_r": e, **{k: _stat([p[k] for p in ps])
                            for k in ("tension_fraction", "compression_fraction", "dpsi_r")},
             "flagged": sum(p["flagged"] for p in ps)}
            for e, ps in sorted(by_eps.items(), reverse=True)]


def aggregate(out: Path, scene: Scene, seeds: list) -> dict:
    """study.json from the per-seed metrics files that exist (failed seeds are listed)."""
    metrics, provenance, probes = {}, {}, []
    for s in sorted(seeds, key=lambda s: s["seed"]):
        run_dir = out / f"seed_{s['seed']}"
        if s["status"] != "complete" or not (run_dir / "metrics.json").exists():
            continue
        metrics[s["seed"]] = read_json(run_dir / "metrics.json", "metrics")
        res = read_json(run_dir / "results.json", "results")
        provenance[s["seed"]] = {"versions": res["versions"], "solver": res["solver"],
                                 "error": res["error"], "timing": res["timing"],
                                 "invocations": res.get("invocations", [])}
        probes += res.get("probes", [])
    levels = _levels([m["levels"] for m in metrics.values()], scene.load.levels)
    extra = _program_entries(list(metrics.values()), scene.load.levels)
    if probes:
        extra["probes"] = _probes(probes)
    refs = [m["reference"] for m in metrics.values()]
    return {"format": STUDY_FORMAT, "scene": scene.to_dict(),
            "seeds": {str(s["seed"]): {k: v for k, v in s.items() if k != "seed"}
                      for s in seeds},
            "completed_seeds": sorted(metrics),
            "provenance": provenance,
            "r": next(iter(metrics.values()))["r"] if metrics else [],
            "reference": _combine(refs) if refs else None,
            "levels": levels, **extra}


def _levels(per_seed: list, levels: list) -> list:
    """Per level: contracted and recovered metrics combined over the seeds' level lists."""
    out = []
    for level in sorted(set(levels)):
        rows = [next(r for r in rows if abs(r["level"] - level) < 1e-9) for rows in per_seed
                if any(abs(r["level"] - level) < 1e-9 for r in rows)]
        entry = {"level": level, "n_seeds": {}}
        for phase in ("contracted", "recovered"):
            have = [r[phase] for r in rows if r[phase] is not None]
            entry["n_seeds"][phase] = len(have)
            entry[phase] = _combine(have) if have else None
        entry["recovery_path"] = _recovery_path([r for r in rows if r["recovered"]])
        out.append(entry)
    _normalise_stiffness(out)
    return out


def _program_entries(metrics: list, levels: list) -> dict:
    """The load programs' parts of study.json: `cycles` (per later cycle, its levels),
    `inclusions` (several inclusions: the levels around the second, third, ...) and `readout`
    (train_sweep: per training cycle and per sweep level, over the seeds)."""
    out = {}
    cycles = sorted({c["cycle"] for m in metrics for c in m.get("cycles", [])})
    if cycles:
        out["cycles"] = [{"cycle": k, "levels": _levels(
            [c["levels"] for m in metrics for c in m.get("cycles", []) if c["cycle"] == k],
            levels)} for k in cycles]
    inclusions = sorted({c["inclusion"] for m in metrics for c in m.get("inclusions", [])})
    if inclusions:
        out["inclusions"] = [{"inclusion": k, "levels": _levels(
            [c["levels"] for m in metrics for c in m.get("inclusions", []) if c["inclusion"] == k],
            levels)} for k in inclusions]
    readouts = [m["readout"] for m in metrics if "readout" in m]
    if readouts:
        out["readout"] = {part: [
            {key: entries[0][key], "n_seeds": len(entries),
             **_combine([{k: v for k, v in e.items() if k != key} for e in entries])}
            for entries in _by(part, key, readouts)]
            for part, key in (("training", "cycle"), ("sweep", "level"))}
    return out


PROBE_KEYS = ("at", "level", "stage", "cycle")
PROBE_VALUES = ("stiffness", "stiffness_from_energy", "force", "energy", "certified", "stable")


def _probes(probes: list) -> list:
    """The seeds' probes grouped by what was probed (virgin, or a contracted or recovered
    state by its level, stage and cycle): `n_seeds` and the combined values."""
    groups = {}
    for p in probes:
        groups.setdefault(tuple(p.get(k) for k in PROBE_KEYS), []).append(p)
    return [dict(zip(PROBE_KEYS, key)) | {"n_seeds": len(ps)} | _combine(
        [{k: p[k] for k in PROBE_VALUES} for p in ps]) for key, ps in groups.items()]


def _by(part: str, key: str, readouts: list) -> list:
    """The entries of readout[part] of every seed, grouped by their `key` (in order)."""
    groups = {}
    for r in readouts:
        for e in r[part]:
            groups.setdefault(round(e[key], 6), []).append(e)
    return [groups[k] for k in sorted(groups)]


def _normalise_stiffness(levels: list):
    """k / k_max with k_max = the largest |mean k| of the family (docs/metrics.md: the paper's
    'k / k_max' assumes some k > 0; the absolute value keeps the sign when every k is
    negative)."""
    for phase in ("contracted", "recovered"):
        have = [lv[phase] for lv in levels if lv[phase] is not None and "k" in lv[phase]]
        for h in (have[0]["k"] if have else {}):
            means = np.array([np.nan if e["k"][h] is None else e["k"][h]["mean"]
                              for e in have], dtype=float)
            k_max = np.nanmax(np.abs(means)) if np.isfinite(means).any() else np.nan
            for e in have:
                st = e["k"][h]
                e.setdefault("k_normalised", {})[h] = None if st is None or not (
                    k_max > 0) else {"mean": st["mean"] / k_max, "sem": st["sem"] / k_max,
                                     "n": st["n"], "k_max": k_max}
