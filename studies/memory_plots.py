"""Figures of docs/memory.md from the study outputs (no re-solving).
Usage: python studies/memory_plots.py RUN13_DIR DYNAMIC_DIR --out docs
  RUN13_DIR: a full 13-level static run (fenics-fiber run scenes/paper.toml --out ...)
  DYNAMIC_DIR: a dynamic run with several levels (--set solver.path=dynamic)
"""
import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from fenics_fiber.exits import report_errors  # noqa: E402
from fenics_fiber.io.files import read_json  # noqa: E402
from fenics_fiber.io.study_files import StudyError  # noqa: E402


def branches(run: Path):
    """The checked branch records of a run directory."""
    files = sorted((run / "branches").glob("*.json"))
    if not files:
        raise StudyError(f"{run}: no branch records (give the --out directory of "
                         "`fenics-fiber run`)")
    return [read_json(p, "branch record") for p in files]


def static_paths(recs: list, out: Path):
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), dpi=110)
    cmap = plt.get_cmap("viridis")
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


def dynamic_recoveries(run: Path) -> list:
    """The recovery records of a run on the dynamic path."""
    recs = [r for r in branches(run) if r["phase"] == "recovery"]
    if not all("time" in s for r in recs for s in r["states"]):
        raise StudyError(f"{run}: not a run on the dynamic path (no times in its states)")
    return recs


def dynamic_residue(recs: list, out: Path):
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
    static, dynamic = branches(Path(args.run13)), dynamic_recoveries(Path(args.dynamic))
    static_paths(static, out)       # both inputs checked before anything is drawn
    dynamic_residue(dynamic, out)


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(), "memory_plots"))
