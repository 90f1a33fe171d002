"""One network's full program: contraction through all 13 levels and recovery from each, with
static continuation (and the implicit-dynamic path on a few levels): wall time, DOFs, Newton
iterations and the split of a Newton iteration into residual assembly, Jacobian assembly and
the linear solve (factorisation + solve + Newton bookkeeping), and the certificate's share.
Prints a table, writes JSON. Usage: python benchmarks/network_program.py [--out DIR]
       [--seed 1] [--dynamic-levels 0.2 0.6]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from fresh_output import fresh

ROOT = Path(__file__).resolve().parent.parent


def program(out: Path, sets: list[str]) -> dict:
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(ROOT / "scenes/paper.toml"),
           "--set", "output.xdmf=false", *sum((["--set", s] for s in sets), []),
           "--out", str(fresh(out))]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    doc = json.loads((out / "results.json").read_text())
    t = doc["solver"]["timing"]
    its = doc["solver"]["newton_iterations"] or 1
    lin = t["newton"] - t["newton.residual"] - t["newton.jacobian"]
    return {"wall_s": wall, "dofs": doc["solver"]["dofs"], "newton_iterations": its,
            "ms_per_iteration": 1e3 * t["newton"] / its,
            "residual_ms": 1e3 * t["newton.residual"] / its,
            "jacobian_ms": 1e3 * t["newton.jacobian"] / its,
            "linear_solve_ms": 1e3 * lin / its,
            "linear_share": lin / t["newton"], "certificate_s": t["certificate"],
            "newton_s": t["newton"], "snaps": sum(e["event"] == "snap"
                                                   for e in doc["solver"]["events"])}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dynamic-levels", nargs="*", type=float, default=[0.2, 0.6])
    args = ap.parse_args()
    base = Path(args.out) / "network_program"
    rows = {"static (13 levels)": program(base / "static", [f"network.seed={args.seed}"])}
    if args.dynamic_levels:
        lv = ", ".join(str(x) for x in args.dynamic_levels)
        rows[f"dynamic ({len(args.dynamic_levels)} levels)"] = program(
            base / "dynamic", [f"network.seed={args.seed}", "solver.path=dynamic",
                               f"load.levels=[{lv}]"])
    print(f"{'path':<20}{'wall [s]':>9}{'dofs':>7}{'Newton':>8}{'ms/it':>7}{'F ms':>6}"
          f"{'J ms':>6}{'LU+solve ms':>12}{'LU share':>9}{'certif. [s]':>12}{'snaps':>6}")
    for name, r in rows.items():
        print(f"{name:<20}{r['wall_s']:>9.1f}{r['dofs']:>7}{r['newton_iterations']:>8}"
              f"{r['ms_per_iteration']:>7.1f}{r['residual_ms']:>6.1f}{r['jacobian_ms']:>6.1f}"
              f"{r['linear_solve_ms']:>12.1f}{100 * r['linear_share']:>8.0f}%"
              f"{r['certificate_s']:>12.1f}{r['snaps']:>6}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "network_program.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
