"""The scheduling policy at scales this machine cannot run: measured task times of a study
replayed through greedy list scheduling (fenics_fiber/experiment/tasks.py) for P = 1 ... 1024
ranks. Prints a table, writes JSON.

The task times are read from each seed's results.json of a study directory:
- `seeds`: one task per seed, its whole solve (timing.total) and metrics, as `study` and
  `sweep` scheduled seeds before the branch pool;
- `branches`: per seed one task for its setup and contraction (network generation, mesh,
  compile, the contraction's wall time), one per recovery, each needing its seed's
  contraction, one for the rest of its solve once its branches are done (the document,
  probes), and one for its metrics (metrics.json `wall_s`, where it was measured): the task
  graph of the branch pool. The scheduler takes the
  ready task with the longest chain after it (bottom level) first.
A sweep of V variants is V copies of the study's tasks (the same measured times: an
assumption, since variants differ in cost). Lower bound: max(total / P, critical path); for
`branches` the critical path is the slowest seed's setup, contraction and longest recovery.

Validation (--check RUN_DIR): one network's serial run directory (benchmarks/branch_ranks.py
writes it) and its measured wall times on 1 and K ranks (from branch_ranks.json): the
prediction for `mpirun -n K fenics-fiber run` is the serial run's time outside its branches,
plus its contraction, plus the recoveries scheduled as that command does (highest level
first) on K ranks.
Usage: python benchmarks/schedule.py STUDY_DIR [--variants 3] [--out out/bench]
       [--check out/bench/branch_ranks/serial --measured out/bench/branch_ranks.json]
"""
import argparse
import json
import os
import sys
from pathlib import Path

from fenics_fiber.experiment.tasks import Task, longest_first, simulate, simulate_graph
from fenics_fiber.io.study_files import open_study

RANKS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)


def seed_tasks(results: dict, prefix: str, metrics_s: float = 0.0) -> tuple[dict, dict, float]:
    """(branch-task costs, their prerequisites, the seed's whole time) of one seed; its
    metrics (metrics_s, measured: metrics.json wall_s) are a task after its finish."""
    timing = results["timing"]
    setup = sum(timing.get(k, 0.0) for k in ("generate", "mesh", "compile"))
    costs, after = {}, {}
    for b in results["branches"]:
        name = f"{prefix}/{b['name']}"
        if b["name"] == "contraction":
            costs[name] = setup + b["wall_s"]
        else:
            costs[name] = b["wall_s"]
            after[name] = [f"{prefix}/contraction"]
    # the rest of the solve (the document from the records, probes) once every branch is done
    costs[f"{prefix}/finish"] = max(timing["total"] - sum(costs.values()), 0.0)
    after[f"{prefix}/finish"] = [n for n in costs if n != f"{prefix}/finish"]
    if metrics_s:
        costs[f"{prefix}/metrics"] = metrics_s
        after[f"{prefix}/metrics"] = [f"{prefix}/finish"]
    return costs, after, timing["total"] + metrics_s


def study_tasks(study_dir: Path, variants: int) -> tuple[dict, dict, dict]:
    """The branch graph (costs, prerequisites) and the seed tasks of `variants` copies of a
    study."""
    st = open_study(study_dir)
    costs, after, seeds = {}, {}, {}
    for v in range(variants):
        for seed in st.completed_seeds:
            run = st.directory / f"seed_{seed}"
            doc = json.loads((run / "results.json").read_text())
            metrics = json.loads((run / "metrics.json").read_text()).get("wall_s", 0.0)
            c, a, total = seed_tasks(doc, f"v{v}/seed_{seed}", metrics)
            costs |= c
            after |= a
            seeds[f"v{v}/seed_{seed}"] = total
    return costs, after, seeds


def table(costs: dict, after: dict, seeds: dict) -> list[dict]:
    rows = []
    for p in RANKS:
        by_seed = simulate_graph(seeds, {}, p)
        by_branch = simulate_graph(costs, after, p)
        rows.append({"ranks": p,
                     "seeds_makespan_s": by_seed["makespan"],
                     "seeds_lower_bound_s": by_seed["lower_bound"],
                     "branches_makespan_s": by_branch["makespan"],
                     "branches_lower_bound_s": by_branch["lower_bound"],
                     "branches_over_bound": by_branch["makespan"] / by_branch["lower_bound"],
                     "branches_efficiency": by_branch["efficiency"]})
    return rows


def check(run_dir: Path, measured: Path) -> list[dict]:
    """Predicted against measured wall times of one network on 1 and K ranks: predicted for
    K cores, and for the cores this machine has (K ranks on fewer cores share them: the
    simulation with min(K, cores) ranks)."""
    doc = json.loads((run_dir / "results.json").read_text())
    b = {x["name"]: x["wall_s"] for x in doc["branches"]}
    rows = []
    for m in json.loads(measured.read_text()):
        outside = m["serial_s"] - sum(b.values())
        recoveries = [Task(n, float(n.split("_")[1])) for n in b if n != "contraction"]
        durations = [b[t.name] for t in longest_first(recoveries)]
        predicted, on_cores = (outside + b["contraction"] + simulate(durations, p)["makespan"]
                               for p in (m["ranks"], min(m["ranks"], os.cpu_count())))
        rows.append({"ranks": m["ranks"], "binding": m["binding"], "serial_s": m["serial_s"],
                     "measured_s": m["parallel_s"], "predicted_s": predicted,
                     "predicted_over_measured": predicted / m["parallel_s"],
                     "cores": os.cpu_count(), "predicted_on_cores_s": on_cores,
                     "predicted_on_cores_over_measured": on_cores / m["parallel_s"]})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study_dir", type=Path)
    ap.add_argument("--variants", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--check", type=Path, help="a serial run directory of one network")
    ap.add_argument("--measured", type=Path, action="append", default=[],
                    help="branch_ranks*.json of that run (repeat for 2 and 4 ranks)")
    args = ap.parse_args()
    report = {"study": str(args.study_dir)}
    for label, v in (("study", 1), (f"sweep of {args.variants}", args.variants)):
        costs, after, seeds = study_tasks(args.study_dir, v)
        rows = table(costs, after, seeds)
        report[label] = {"tasks": len(costs), "seeds": len(seeds),
                         "total_s": sum(costs.values()), "rows": rows}
        print(f"{label}: {len(seeds)} seeds, {len(costs)} branch tasks, "
              f"{sum(costs.values()):.1f} s of branch work")
        print("| ranks | seeds as tasks [s] | its bound [s] | branches as tasks [s] | "
              "its bound [s] | makespan / bound | efficiency |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['ranks']} | {r['seeds_makespan_s']:.1f} | "
                  f"{r['seeds_lower_bound_s']:.1f} | {r['branches_makespan_s']:.1f} | "
                  f"{r['branches_lower_bound_s']:.1f} | {r['branches_over_bound']:.3f} | "
                  f"{r['branches_efficiency']:.3f} |")
    if args.check:
        if not args.measured:
            sys.exit("schedule.py: --check needs --measured (branch_ranks.json)")
        report["validation"] = [row for m in args.measured for row in check(args.check, m)]
        print("| ranks | binding | serial [s] | measured [s] | predicted, K cores [s] | "
              "predicted / measured | predicted, this machine's cores [s] | "
              "predicted / measured |")
        print("|---|---|---|---|---|---|---|---|")
        for r in report["validation"]:
            print(f"| {r['ranks']} | {r['binding']} | {r['serial_s']:.1f} | "
                  f"{r['measured_s']:.1f} | {r['predicted_s']:.1f} | "
                  f"{r['predicted_over_measured']:.3f} | {r['predicted_on_cores_s']:.1f} | "
                  f"{r['predicted_on_cores_over_measured']:.3f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "schedule.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
