"""One network's program on 1 and K MPI ranks, its recoveries as tasks (the paper scene, seed
1, all 13 levels, static path): wall time and speed-up with Open MPI's default binding of a
rank to a core and without binding, the recoveries' summed times on 1 and K ranks (what
contention costs), the makespan the scheduling policy predicts from the serial times
(experiment/tasks.simulate) and whether every state is bitwise the serial run's. Prints a
table, writes JSON.
Usage: python benchmarks/branch_ranks.py [--out DIR] [--seed 1] [--ranks 2]
(more ranks than cores run oversubscribed and unbound: what the scheduler does with too many
ranks, not a speed-up this machine can show)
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

from fenics_fiber.experiment.tasks import Task, longest_first, simulate

ROOT = Path(__file__).resolve().parent.parent


def program(out: Path, seed: int, ranks: int, binding: str | None = None) -> dict:
    """One run of the program on `ranks` ranks (more ranks than cores: oversubscribed)."""
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(ROOT / "scenes/paper.toml"),
           "--set", "output.xdmf=false", "--set", f"network.seed={seed}",
           "--out", str(fresh(out))]
    if ranks > 1:
        cmd = [shutil.which("mpirun"), "-n", str(ranks)] + \
            (["--allow-run-as-root"] if os.geteuid() == 0 else []) + \
            (["--bind-to", binding] if binding else []) + \
            (["--oversubscribe"] if ranks > os.cpu_count() else []) + cmd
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
    b = serial["branches"]
    recoveries = [Task(n, float(n.split("_")[1])) for n in b if n.startswith("recovery")]
    durations = [b[t.name] for t in longest_first(recoveries)]
    sim = simulate(durations, args.ranks)
    rows = []
    # Open MPI binds each rank to a core by default; --bind-to none leaves placement to the
    # kernel (on this VM the faster of the two)
    # (more ranks than cores cannot be bound one to a core: unbound only)
    for binding in ("core", "none") if args.ranks <= os.cpu_count() else ("none",):
        parallel = program(base / f"ranks_{args.ranks}_{binding}", args.seed, args.ranks,
                           binding)
        rows.append({"seed": args.seed, "ranks": args.ranks, "binding": binding,
                     "serial_s": serial["wall_s"], "parallel_s": parallel["wall_s"],
                     "speedup": serial["wall_s"] / parallel["wall_s"],
                     "contraction_s": b["contraction"], "recoveries_s": sum(durations),
                     "recoveries_on_ranks_s": sum(v for k, v in parallel["branches"].items()
                                                  if k.startswith("recovery")),
                     "longest_recovery_s": max(durations),
                     "predicted_recovery_makespan_s": sim["makespan"],
                     "recovery_lower_bound_s": sim["lower_bound"],
                     "bitwise_same_states": serial["states"] == parallel["states"]})
    print(f"{'ranks':>5}{'binding':>8}{'serial [s]':>11}{'K ranks [s]':>12}{'speed-up':>9}"
          f"{'contraction':>12}{'recov. 1 rank':>14}{'recov. K ranks':>15}{'predicted':>10}"
          f"{'bitwise':>8}")
    for r in rows:
        print(f"{r['ranks']:>5}{r['binding']:>8}{r['serial_s']:>11.1f}{r['parallel_s']:>12.1f}"
              f"{r['speedup']:>9.2f}{r['contraction_s']:>12.1f}{r['recoveries_s']:>14.1f}"
              f"{r['recoveries_on_ranks_s']:>15.1f}{r['predicted_recovery_makespan_s']:>10.1f}"
              f"{str(r['bitwise_same_states']):>8}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    name = "branch_ranks.json" if args.ranks == 2 else f"branch_ranks_{args.ranks}.json"
    (Path(args.out) / name).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
