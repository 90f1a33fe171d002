"""Figures of docs/memory.md from the study outputs (no re-solving).
Usage: python studies/memory_plots.py RUN13_DIR DYNAMIC_DIR --out docs
  RUN13_DIR: a full 13-level static run (fenics-fiber run scenes/paper.toml --out ...)
  DYNAMIC_DIR: a dynamic run with several levels (--set solver.path=dynamic)
"""
import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def branches(run: Path):
    return [json.loads(p.read_text()) for p in sorted((run / "branches").glob("*.json"))]


def static_paths(run: Path, out: Path):
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), dpi=110)
    cmap = plt.get_cmap("viridis")
    recs = branches(run)
    levels = sorted({r["level"] for r in recs if r["phase"] == "recovery"})
    for r in recs:
        eps = [s["eps_r"] for s in r["states"]]
        if r["phase"] == "contraction":
            style = dict(color="k", lw=2, label="contraction")
        else:
            style = dict(color=cmap(levels.index(r["level"]) / max(len(levels) - 1, 1)), lw=1)
        ax[0].plot(eps, [s["energy"] for s in r["states"]], **style)
        ax[1].plot(eps, [s["excess_length_2Lf"] for s in r["states"]], **style)
        ax[2].semilogy(eps, [max(s["min_eigenvalue"], 1e-12) for s in r["states"]], **style)
        for e in r.get("events", []):
            if e["event"] == "snap":
                ax[2].axvline(e["load"], color="r", lw=0.5, alpha=0.5)
    ax[0].set_ylabel("strain energy (EA L_f)")
    ax[1].set_ylabel("excess length within 2 L_f (L_f)")
    ax[2].set_ylabel("lowest tangent eigenvalue")
    for a in ax:
        a.set_xlabel("eps_r")
    ax[0].legend(fontsize=7)
    fig.suptitle("static continuation, rigid inclusion, seed 1 (colour: recovery from each "
                 "level; red: snaps)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "memory-static-paths.png")
    plt.close(fig)


def dynamic_residue(run: Path, out: Path):
    recs = [r for r in branches(run) if r["phase"] == "recovery"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110)
    for r in recs:
        t = [s["time"] for s in r["states"]]
        ax[0].semilogy(t, [max(s["energy"], 1e-30) for s in r["states"]],
                       label=f"from {r['level']:.0%}")
        ax[1].semilogy(t, [max(s["kinetic_energy"], 1e-30) for s in r["states"]])
    ax[0].set_ylabel("strain energy")
    ax[1].set_ylabel("kinetic energy")
    for a in ax:
        a.set_xlabel("time in the recovery step (s): ramp 0-100, hold 100-200")
    ax[0].legend(fontsize=7)
    fig.suptitle("implicit-dynamic recovery (rho 1e-4, alpha 0.007): the residue still moves",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "memory-dynamic-recovery.png")
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run13")
    ap.add_argument("dynamic")
    ap.add_argument("--out", default="docs")
    args = ap.parse_args()
    out = Path(args.out)
    static_paths(Path(args.run13), out)
    dynamic_residue(Path(args.dynamic), out)


if __name__ == "__main__":
    main()
