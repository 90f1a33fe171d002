"""What accuracy costs in time: one setting changed at a time around the paper scene's defaults,
on the same networks (seeds) and levels. For each setting it reports the solve time, peak
memory, DOFs and Newton iterations. It also reports the error of the headline metrics against
the reference (8 elements per segment, the finest mesh) and against the default.

Each setting is a `fenics-fiber study` in OUT/accuracy/<name>; a rerun reuses finished ones,
and the times come from their own results files. Prints a table and writes
OUT/accuracy_cost.json, OUT/accuracy_cost.md (the table) and OUT/accuracy_cost.png (Pareto).
Usage: python benchmarks/accuracy_cost.py [--out DIR] [--jobs 2] [--only NAME ...]
"""
import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from fresh_output import fresh

from fenics_fiber.io.files import read_json
from fenics_fiber.io.results import lookup
from fenics_fiber.io.study_files import read_study

ROOT = Path(__file__).resolve().parent.parent
SEEDS = [1, 2]
LEVELS = [0.12, 0.3, 0.6]
REFERENCE = "elements-8"
DEFAULT = "default"
SETTINGS = {   # name -> scene overrides (one change from the paper scene each)
    "elements-1": ["network.elements_per_segment=1"],
    DEFAULT: [],
    "elements-4": ["network.elements_per_segment=4"],
    REFERENCE: ["network.elements_per_segment=8"],
    "P1-1point": ["model.degree=1", "model.quadrature_degree=1"],
    "P2-3point": ["model.quadrature_degree=4"],
    "steps-coarse": ["load.record_every=0.1"],
    "steps-fine": ["load.record_every=0.005"],
    "newton-loose": ["solver.rtol=1e-6", "solver.atol=1e-8", "solver.displacement_tol=1e-5"],
    "newton-tight": ["solver.rtol=1e-12", "solver.atol=1e-14", "solver.displacement_tol=1e-10"],
    "compliant-1e2": ["inclusion.model='compliant'", "inclusion.stiffness_ratio=1e2"],
    "compliant-1e4": ["inclusion.model='compliant'", "inclusion.stiffness_ratio=1e4"],
    "compliant-1e8": ["inclusion.model='compliant'", "inclusion.stiffness_ratio=1e8"],
    "dynamic": ["solver.path='dynamic'"],
    "dynamic-damping-0.05": ["solver.path='dynamic'", "dynamics.damping=0.05"],
    "dynamic-dt-0.5": ["solver.path='dynamic'", "dynamics.time_step=0.5"],
    "domain-46": ["network.domain_size=46.0"],
}
# headline metrics: (label, path in a metrics.json level row, kind)
HEADLINE = [
    ("psi1 profile", "contracted.psi1.profile", "profile"),
    ("dpsi profile", "recovered.dpsi.profile", "profile"),
    ("xi(2Lf)", "recovered.psi2.region_total.2.0", "scalar"),
    ("Leff/Lt contracted", "contracted.tension_fraction.2.0", "scalar"),
    ("Leff/Lt recovered", "recovered.tension_fraction.2.0", "scalar"),
    ("|dS/dr|_r contracted", "contracted.dSdr_r.2.0", "scalar"),
]
R_PROFILE = 4.0     # L_f: profiles compared over r_j <= this
ROUND_OFF = 1e-9    # a metric whose reference size is below this is round-off


def run_setting(name: str, out: Path) -> Path:
    d = out / "accuracy" / name
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "study", str(ROOT / "scenes/paper.toml"),
           "--out", str(fresh(d)), "--set", "output.xdmf=false", "--set", f"study.seeds={SEEDS}",
           "--set", f"load.levels={LEVELS}"]
    for s in SETTINGS[name]:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        print(f"{name}: study failed (exit {r.returncode}): {r.stderr.strip()[-300:]}",
              file=sys.stderr)
    return d


def load(d: Path) -> dict:
    """Per seed: level rows of metrics.json and the cost from results.json."""
    out = {"seeds": {}, "cost": {"solve_s": 0.0, "newton_iterations": 0, "dofs": None,
                                 "flagged_states": 0}}
    study = read_study(d)
    out["cost"]["peak_rss_mib"] = 0.0
    out["complete"] = study["completed_seeds"] == SEEDS and all(
        v["status"] == "complete" for v in study["seeds"].values())
    for seed in study["completed_seeds"]:
        res = read_json(d / f"seed_{seed}" / "results.json", "results")
        met = read_json(d / f"seed_{seed}" / "metrics.json", "metrics")
        out["seeds"][seed] = {round(r["level"], 6): r for r in met["levels"]}
        out["r"] = np.array(met["r"])
        c = out["cost"]
        c["solve_s"] += res["timing"]["total"]
        c["peak_rss_mib"] = max(c["peak_rss_mib"], res["timing"]["peak_rss_mib"])
        c["newton_iterations"] += res["solver"]["newton_iterations"]
        c["dofs"] = res["solver"]["dofs"]
        c["flagged_states"] += sum(bool(s["flagged"]) for s in res["states"])
    return out


def errors(run: dict, ref: dict) -> dict:
    """Largest absolute difference over the seeds and levels the reference has, of each
    headline metric (nan when the setting lacks one of them)."""
    result = {}
    for label, path, kind in HEADLINE:
        worst = 0.0
        for seed, rows in ref["seeds"].items():
            for level, ref_row in rows.items():
                row = run["seeds"].get(seed, {}).get(level)
                a, b = lookup(row, path) if row else None, lookup(ref_row, path)
                if b is None:               # the reference has no such state: not compared
                    continue
                if a is None:               # the setting lost a state the reference has
                    worst = np.nan
                    continue
                a = np.array(a, dtype=float)
                b = np.array(b, dtype=float)
                if kind == "profile":
                    sel = run["r"] <= R_PROFILE
                    a, b = a[sel], b[sel]
                worst = max(worst, float(np.nanmax(np.abs(a - b))))
        result[label] = worst
    return result


def scale(ref: dict) -> dict:
    """Size of each headline metric in the reference (largest |value|), to normalise errors."""
    out = {}
    for label, path, kind in HEADLINE:
        vals = [np.nanmax(np.abs(np.array(lookup(r, path), dtype=float)))
                for rows in ref["seeds"].values() for r in rows.values()
                if lookup(r, path) is not None]
        out[label] = float(max(vals)) if vals else np.nan
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--jobs", type=int, default=1, help="settings solved at once (each serial)")
    ap.add_argument("--only", nargs="*", default=None, help="setting names (default: all)")
    args = ap.parse_args()
    out = Path(args.out)
    names = args.only or list(SETTINGS)
    for needed in (REFERENCE, DEFAULT):
        if needed not in names:
            names.append(needed)
    with ThreadPoolExecutor(args.jobs) as pool:
        dirs = dict(zip(names, pool.map(lambda n: run_setting(n, out), names)))
    data = {n: load(d) for n, d in dirs.items() if (d / "study.json").exists()}
    ref, default = data[REFERENCE], data[DEFAULT]
    sizes = scale(ref)
    rows = []
    for n in names:
        if n not in data:
            continue
        e_ref, e_def = errors(data[n], ref), errors(data[n], default)
        # the headline error: the largest error relative to the metric's size, over the
        # metrics that are not at round-off in the reference (xi after a static recovery is)
        rel = max((e_ref[k] / sizes[k] for k in e_ref if sizes[k] > ROUND_OFF),
                  default=np.nan)
        rows.append({"setting": n, "overrides": SETTINGS[n], "complete": data[n]["complete"],
                     **data[n]["cost"], "error_vs_reference": e_ref,
                     "error_vs_default": e_def, "headline_relative_error": rel})
    doc = {"seeds": SEEDS, "levels": LEVELS, "reference": REFERENCE, "metric_sizes": sizes,
           "jobs": args.jobs, "rows": rows}
    (out / "accuracy_cost.json").write_text(json.dumps(doc, indent=1, default=float))
    labels = [h[0] for h in HEADLINE]
    head = ("| setting | solve s (2 seeds) | peak MiB | dofs | Newton its | flagged | "
            + " | ".join(labels) + " | headline rel. error |")
    lines = [head, "|" + "---|" * (7 + len(labels))]
    for r in rows:
        lines.append(f"| {r['setting']} | {r['solve_s']:.1f} | {r['peak_rss_mib']:.0f} | "
                     f"{r['dofs']} | {r['newton_iterations']} | {r['flagged_states']} | "
                     + " | ".join(f"{r['error_vs_reference'][k]:.1e}" for k in labels)
                     + f" | {r['headline_relative_error']:.1e} |")
    table = "\n".join(lines)
    (out / "accuracy_cost.md").write_text(
        f"Errors: largest |difference| from `{REFERENCE}` over seeds {SEEDS} and levels "
        f"{LEVELS} (profiles over r <= {R_PROFILE} L_f).\n\n" + table + "\n")
    print(table)
    pareto(rows, out / "accuracy_cost.png")


def pareto(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    seen = {}
    for r in rows:
        e = r["headline_relative_error"]
        if r["setting"] == REFERENCE or not np.isfinite(e):
            continue
        other = r["setting"].startswith("domain")       # another network, not a refinement
        colour = "C3" if r["setting"].startswith("dynamic") else "0.5" if other else "C0"
        ax.scatter(r["solve_s"], e, color=colour, marker="s" if other else "o")
        key = f"{e:.1e}"                                  # stagger labels of equal errors
        k = seen[key] = seen.get(key, -1) + 1
        ax.annotate(r["setting"], (r["solve_s"], e), fontsize=6, xytext=(4, 2 - 7 * k),
                    textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("solve time for 2 networks x 3 levels, s (serial)")
    ax.set_ylabel(f"headline error vs {REFERENCE} (relative, worst metric)")
    ax.set_title("Accuracy vs cost (blue: static continuation, red: implicit dynamics, grey "
                 "square: a larger domain, i.e. another network)", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=150)


if __name__ == "__main__":
    main()
