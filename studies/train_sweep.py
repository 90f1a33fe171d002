"""Train-sweep read-outs (docs/protocols.md): the paper's network trained with two cycles at
each training level, then swept 10 ... 60%; elastic and with axial plasticity. Each case is
`fenics-fiber run scenes/train-sweep.toml --set ...` into OUT/<case>/ (resumable); the
read-out (metrics.json `readout`, probe stiffness of each recovered state) goes to
OUT/train_sweep.json, a markdown table on stdout and OUT/train_sweep.png.
Usage: python studies/train_sweep.py [--out DIR] [--seed N]
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from fenics_fiber.exits import report_errors  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FF = [sys.executable, "-m", "fenics_fiber.cli"]
SWEEP = "[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]"
MODELS = {"elastic": [], "plastic": ["mechanisms.plasticity.enabled=true",
                                     "mechanisms.plasticity.yield_strain=0.005"]}
TRAIN = (0.2, 0.4)


def run_case(out: Path, seed: int, model: str, train: float) -> dict:
    """One run (resumed if it exists); its read-out per sweep level."""
    sets = [f"network.seed={seed}", f"load.levels={SWEEP}", f"load.train_level={train}",
            "probe.enabled=true", "output.xdmf=false", *MODELS[model]]
    cmd = FF + ["run", str(ROOT / "scenes" / "train-sweep.toml"),
                *sum((["--set", s] for s in sets), []), "--out", str(out)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode:
        sys.exit(f"{out}: the run failed: {p.stderr.strip().splitlines()[-1]}")
    metrics = json.loads((out / "metrics.json").read_text())
    doc = json.loads((out / "results.json").read_text())
    probes = doc["probes"]
    stiff = {p["level"]: p["stiffness"] for p in probes if p.get("stage") == "sweep"}
    virgin = next(p["stiffness"] for p in probes if p["at"] == "virgin")
    sol, v = doc["scene"]["solver"], doc["versions"]
    settings = (f"fenics_fiber {v.get('fenics_fiber')}, dolfinx {v.get('dolfinx')}; LU "
                f"{sol['lu']}, rtol {sol['rtol']:g}, displacement_tol "
                f"{sol['displacement_tol']:g}")
    return {"model": model, "train_level": train, "virgin_stiffness": virgin,
            "settings": settings, "sweep": [
        {"level": r["level"], "xi": r["xi"]["2.0"], "max_displacement": r["max_displacement"],
         "stiffness": stiff.get(r["level"]), "flagged": r["flagged"]}
        for r in metrics["readout"]["sweep"]]}


def figure(cases: list, path: Path, seed: int):
    """Read-out against sweep level, one curve per trained level, per model."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for c in cases:
        lv = [r["level"] for r in c["sweep"]]
        style = "-o" if c["model"] == "plastic" else ":x"
        label = f"{c['model']}, trained at {c['train_level']:.0%}"
        axes[0].plot(lv, [max(abs(r["xi"]), 1e-18) for r in c["sweep"]], style, label=label)
        axes[1].plot(lv, [max(r["max_displacement"], 1e-18) for r in c["sweep"]], style,
                     label=label)
        axes[2].plot(lv, [r["stiffness"] / c["virgin_stiffness"] for r in c["sweep"]], style,
                     label=label)
    for ax, t in zip(axes, ("|ξ(recovered) − ξ(trained)| (2 L_f)",
                            "max |u − u_trained| near the inclusion, L_f",
                            "probe stiffness / virgin")):
        ax.set_xlabel("sweep level ε_r")
        ax.set_title(t, fontsize=9)
    axes[0].set_yscale("log")
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.text(0.01, 0.01, f"seed {seed}, 23 L_f, rigid inclusion, static continuation "
             "(certified states), two training cycles; plastic: ε_y = 0.005, H/EA = 0.1, "
             f"tension only; {cases[0]['settings']}", fontsize=6)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=130)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/train-sweep")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    out = Path(args.out)
    cases = [run_case(out / f"{m}-train{t}", args.seed, m, t) for m in MODELS for t in TRAIN]
    (out / "train_sweep.json").write_text(json.dumps(cases, indent=1))
    figure(cases, out / "train_sweep.png", args.seed)
    print("| model | trained at | sweep level | ξ change (2 L_f) | max abs u change | "
          "probe / virgin | flagged |")
    print("|---|---|---|---|---|---|---|")
    for c in cases:
        for r in c["sweep"]:
            print(f"| {c['model']} | {c['train_level']:.0%} | {r['level']:.0%} | "
                  f"{r['xi']:.2e} | {r['max_displacement']:.2e} | "
                  f"{r['stiffness'] / c['virgin_stiffness']:.4f} | {r['flagged']} |")


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(), "train_sweep"))
