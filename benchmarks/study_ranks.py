"""A study on K MPI ranks, its seeds' branches as tasks (experiment/branch_pool.py): the
makespan against the work it scheduled (the seeds' own solve times, each the sum of its
tasks, and their metrics' times) divided by K, and that work's critical path (the slowest
seed's setup, contraction and longest recovery). Prints a table, writes JSON; the study
directory keeps the measured task times for benchmarks/schedule.py.
Usage: python benchmarks/study_ranks.py [--ranks 2] [--out out/bench] [--set KEY=VALUE ...]
  e.g. --set network.generator=lab --set "study.seeds=[1001, 1002, ..., 1008]"
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from fresh_output import fresh
from schedule import study_tasks

from fenics_fiber.experiment.tasks import simulate_graph

ROOT = Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--name", default="study_ranks")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    out = fresh(args.out / args.name)
    cmd = [shutil.which("mpirun"), "-n", str(args.ranks)] + \
        (["--allow-run-as-root"] if os.geteuid() == 0 else []) + \
        [sys.executable, "-m", "fenics_fiber.cli", "study", str(ROOT / "scenes/paper.toml"),
         "--set", "output.xdmf=false", *sum((["--set", s] for s in args.set), []),
         "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    study = json.loads((out / "study.json").read_text())
    # a seed's work: its tasks' solve time summed over the ranks, and its metrics
    work = {s: p["timing"]["total"] + json.loads(
        (out / f"seed_{s}" / "metrics.json").read_text())["wall_s"]
        for s, p in study["provenance"].items()}
    costs, after, _ = study_tasks(out, 1)
    sim = simulate_graph(costs, after, args.ranks)
    row = {"ranks": args.ranks, "sets": args.set, "seeds": len(work),
           "wall_s": wall, "study_wall_s": study["timing"]["wall_s"],
           "work_s": sum(work.values()), "work_per_rank_s": sum(work.values()) / args.ranks,
           "makespan_over_work_per_rank": study["timing"]["wall_s"] /
           (sum(work.values()) / args.ranks),
           "critical_path_s": sim["critical_path"], "predicted_makespan_s": sim["makespan"],
           "per_seed_work_s": work}
    print("| ranks | seeds | study wall [s] | work [s] | work / ranks [s] | wall / (work / ranks) "
          "| critical path [s] | simulated makespan [s] |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| {row['ranks']} | {row['seeds']} | {row['study_wall_s']:.1f} | "
          f"{row['work_s']:.1f} | {row['work_per_rank_s']:.1f} | "
          f"{row['makespan_over_work_per_rank']:.3f} | {row['critical_path_s']:.1f} | "
          f"{row['predicted_makespan_s']:.1f} |")
    (args.out / f"{args.name}.json").write_text(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
