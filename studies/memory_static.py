"""Does the recovered network remember? Static continuation, swept over networks (seeds),
node density, outer boundary, inclusion model (rigid, compliant) and load-step size.

Each case is `fenics-fiber run scenes/paper.toml --set ...` into OUT/<case>/ (resumable);
the summary (per case and level: recovered energy, max |u|, excess length within 2 L_f,
certificate, snaps along the recovery path, perturbation test) goes to OUT/summary.json and
a markdown table on stdout. Usage: python studies/memory_static.py [--out DIR] [--quick]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from fenics_fiber.exits import report_errors

ROOT = Path(__file__).resolve().parent.parent
LEVELS = "[0.2, 0.4, 0.6]"


def cases(quick: bool):
    out = []
    for seed in (1, 2, 3):
        out.append((f"d2-s{seed}-free", [f"network.seed={seed}"]))
        out.append((f"d2-s{seed}-clamped", [f"network.seed={seed}", "network.boundary=clamped"]))
    out.append(("d2-s1-free-fine-steps", ["network.seed=1", "load.record_every=0.005"]))
    for seed in (1, 2):
        out.append((f"compliant-d2-s{seed}", [f"network.seed={seed}",
                                              "inclusion.model=compliant",
                                              "inclusion.stiffness_ratio=1e8"]))
    for dens, seeds in ((3, (1,)), (4, (1, 2)), (8, (1,)), (12, (1,))):
        for seed in seeds:
            out.append((f"d{dens}-s{seed}-free", [f"network.seed={seed}",
                                                  f"network.density={dens}"]))
    return out[:2] if quick else out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/memory")
    ap.add_argument("--quick", action="store_true", help="two cases only")
    args = ap.parse_args()
    out = Path(args.out)
    rows = []
    for name, sets in cases(args.quick):
        cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(ROOT / "scenes/paper.toml"),
               "--set", f"load.levels={LEVELS}", "--set", "output.xdmf=false",
               *sum((["--set", s] for s in sets), []), "--out", str(out / name)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        print(f"{name}: exit {p.returncode}, {wall:.0f} s", file=sys.stderr, flush=True)
        if not (out / name / "results.json").exists():
            rows.append({"case": name, "error": p.stderr[-500:]})
            continue
        doc = json.loads((out / name / "results.json").read_text())
        net = doc["effects"]["network"]
        for r in doc["recoveries"]:
            f = r["final"] or {}
            rows.append({"case": name, "segments": net["n_segments"],
                         "attachment": net["n_attachment_nodes"], "dofs": doc["solver"]["dofs"],
                         "level": r["level"], "status": r["status"], **f,
                         "snaps": r["snaps"], "path_min_eigenvalue": r["path"]["min_eigenvalue"],
                         "path_max_negative": r["path"]["max_negative_eigenvalues"],
                         "perturbation_return": r["perturbation_return"], "wall_s": wall})
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    print("| case | segments | attach | level | status | energy | max abs u | excess 2Lf | "
          "bound | neg | snaps | min eig on path | perturbation |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r and "level" not in r:
            print(f"| {r['case']} | failed: {r['error'][:60]} |")
            continue
        g = lambda k: r.get(k)  # noqa: E731
        fmt = lambda v: "-" if v is None else f"{v:.1e}"  # noqa: E731
        print(f"| {r['case']} | {g('segments')} | {g('attachment')} | {g('level')} | "
              f"{g('status')} | {fmt(g('energy'))} | {fmt(g('max_displacement'))} | "
              f"{fmt(g('excess_length_2Lf'))} | {fmt(g('displacement_error_bound'))} | "
              f"{g('negative_eigenvalues')} | {g('snaps')} | {fmt(g('path_min_eigenvalue'))} | "
              f"{fmt(g('perturbation_return'))} |")


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(), "memory_static"))
