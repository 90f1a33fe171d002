"""One network's program on 1 and K MPI ranks, its recoveries as tasks (the paper scene, seed
1, all 13 levels, static path): wall time, speed-up, the tasks' measured times, the makespan
the scheduling policy predicts from them (experiment/tasks.simulate) and whether every state
is bitwise the serial run's. Prints a table, writes JSON.
Usage: python benchmarks/branch_ranks.py [--out DIR] [--seed 1] [--ranks 2]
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

from fenics_fiber.experiment.tasks import longest_first, simulate, Task

ROOT = Path(__file__).resolve().parent.parent


def program(out: Path, seed: int, ranks: int) -> dict:
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(ROOT / "scenes/paper.toml"),
           "--set", "output.xdmf=false", "--set", f"network.seed={seed}",
           "--out", str(fresh(out))]
    if ranks > 1:
        cmd = [shutil.which("mpirun"), "-n", str(ranks)] + \
            (["--allow-run-as-root"] if os.geteuid() == 0 else []) + cmd
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    doc = json.loads((out / "results.json").read_text())
    return {"wall_s": wall, "branches": {b["name"]: b["wall_s"] for b in doc["branches"]},
            "states": [{k: v for k, v in s.items() if k != "state_sha256"}
                       for s in doc["states"]]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ranks", type=int, default=2)
    args = ap.parse_args()
    base = Path(args.out) / "branch_ranks"
    serial = program(base / "serial", args.seed, 1)
    parallel = program(base / f"ranks_{args.ranks}", args.seed, args.ranks)
    b = serial["branches"]
    recoveries = [Task(n, float(n.split("_")[1])) for n in b if n.startswith("recovery")]
    durations = [b[t.name] for t in longest_first(recoveries)]
    sim = simulate(durations, args.ranks)
    row = {"seed": args.seed, "ranks": args.ranks, "serial_s": serial["wall_s"],
           "parallel_s": parallel["wall_s"], "speedup": serial["wall_s"] / parallel["wall_s"],
           "contraction_s": b["contraction"], "recoveries_s": sum(durations),
           "longest_recovery_s": max(durations),
           "predicted_recovery_makespan_s": sim["makespan"],
           "recovery_lower_bound_s": sim["lower_bound"],
           "bitwise_same_states": serial["states"] == parallel["states"]}
    print(f"{'ranks':>5}{'serial [s]':>11}{'K ranks [s]':>12}{'speed-up':>9}"
          f"{'contraction':>12}{'recoveries':>11}{'longest':>8}{'predicted':>10}"
          f"{'bitwise':>8}")
    print(f"{args.ranks:>5}{row['serial_s']:>11.1f}{row['parallel_s']:>12.1f}"
          f"{row['speedup']:>9.2f}{row['contraction_s']:>12.1f}{row['recoveries_s']:>11.1f}"
          f"{row['longest_recovery_s']:>8.1f}{row['predicted_recovery_makespan_s']:>10.1f}"
          f"{str(row['bitwise_same_states']):>8}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "branch_ranks.json").write_text(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
