"""The scheduling policy at scales this machine cannot run: measured task times of a study
replayed through greedy list scheduling (fenics_fiber/experiment/tasks.py) for P = 1 ... 1024
ranks. Prints a table, writes JSON.

The task times are read from each seed's results.json of a study directory:
- `seeds`: one task per seed, its whole solve (timing.total), as `study` and `sweep` schedule
  seeds today;
- `branches`: per seed one task for its setup and contraction (network generation, mesh,
  compile, the contraction's wall time), one per recovery, each needing its seed's
  contraction, and one for the rest of its solve once its branches are done (the document,
  probes): the task graph of a pool whose tasks are branches. The scheduler takes the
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
import sys
from pathlib import Path

from fenics_fiber.experiment.tasks import Task, longest_first, simulate, simulate_graph
from fenics_fiber.io.study_files import open_study

RANKS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)


def seed_tasks(results: dict, prefix: str) -> tuple[dict, dict, float]:
    """(branch-task costs, their prerequisites, the seed's whole solve time) of one seed."""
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
    return costs, after, timing["total"]


def study_tasks(study_dir: Path, variants: int) -> tuple[dict, dict, dict]:
    """The branch graph (costs, prerequisites) and the seed tasks of `variants` copies of a
    study."""
    st = open_study(study_dir)
    costs, after, seeds = {}, {}, {}
    for v in range(variants):
        for seed in st.completed_seeds:
            doc = json.loads((st.directory / f"seed_{seed}" / "results.json").read_text())
            c, a, total = seed_tasks(doc, f"v{v}/seed_{seed}")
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
    """Predicted against measured wall times of one network on 1 and K ranks."""
    doc = json.loads((run_dir / "results.json").read_text())
    b = {x["name"]: x["wall_s"] for x in doc["branches"]}
    rows = []
    for m in json.loads(measured.read_text()):
        outside = m["serial_s"] - sum(b.values())
        recoveries = [Task(n, float(n.split("_")[1])) for n in b if n != "contraction"]
        sim = simulate([b[t.name] for t in longest_first(recoveries)], m["ranks"])
        predicted = outside + b["contraction"] + sim["makespan"]
        rows.append({"ranks": m["ranks"], "binding": m["binding"], "serial_s": m["serial_s"],
                     "measured_s": m["parallel_s"], "predicted_s": predicted,
                     "predicted_over_measured": predicted / m["parallel_s"]})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study_dir", type=Path)
    ap.add_argument("--variants", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--check", type=Path, help="a serial run directory of one network")
    ap.add_argument("--measured", type=Path, help="branch_ranks.json of that run")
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
        report["validation"] = check(args.check, args.measured)
        print("| ranks | binding | serial [s] | measured [s] | predicted [s] | "
              "predicted / measured |")
        print("|---|---|---|---|---|---|")
        for r in report["validation"]:
            print(f"| {r['ranks']} | {r['binding']} | {r['serial_s']:.1f} | "
                  f"{r['measured_s']:.1f} | {r['predicted_s']:.1f} | "
                  f"{r['predicted_over_measured']:.3f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "schedule.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
