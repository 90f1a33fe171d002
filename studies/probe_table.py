"""Probe stiffness of recovered against virgin matrix, over a study's seeds (nothing re-solved).

Usage: python studies/probe_table.py STUDY_DIR [STUDY_DIR ...] > table.md
Needs studies run with probe.enabled = true. For each study and level: the mean and standard
error over seeds of k_rec / k_virgin - 1 (the recovered matrix's change of probe stiffness), the
range of k_rec / k_virgin over the seeds, and the mean of the recovered state's residual radial
force F (EA L_f units); and how many probes were certified stable.
"""
import sys
from pathlib import Path

import numpy as np

from fenics_fiber.analysis.provenance import mechanisms_text
from fenics_fiber.analysis.probes import recovered_probes
from fenics_fiber.exits import report_errors
from fenics_fiber.io.study_files import read_study


def mean_sem(values) -> str:
    v = np.asarray(values, float)
    sem = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
    return f"{v.mean():.3g} ± {sem:.2g}"


def table(study_dir: Path) -> list[str]:
    doc = read_study(study_dir)
    seeds = doc["completed_seeds"]
    per_seed = recovered_probes(study_dir, seeds)
    virgin = [r["virgin"]["stiffness"] for r in per_seed]
    per_level, certified, total = {}, 0, 0
    for r in per_seed:
        for p in [r["virgin"], *r["recovered"].values()]:
            certified += p["certified"] and p["stable"]
            total += 1
        for level, p in r["recovered"].items():
            per_level.setdefault(level, []).append((p["ratio"] - 1.0, p["force"]))
    label = mechanisms_text(doc["scene"]).removeprefix("; ") or "elastic"
    rows = [f"### {study_dir.name}: {label}; seeds {seeds}; virgin k = {mean_sem(virgin)} "
            f"(EA L_f units); probes certified stable: {certified} of {total}", "",
            "| level | k_rec / k_virgin − 1 | k_rec / k_virgin: range | residual force F_rec |",
            "|---|---|---|---|"]
    for level in sorted(per_level):
        dk, force = zip(*per_level[level])
        rows.append(f"| {level:g} | {mean_sem(dk)} | {1 + min(dk):.3g}–{1 + max(dk):.3g} | "
                    f"{mean_sem(force)} |")
    return rows + [""]


def main(paths):
    if not paths:
        raise SystemExit(__doc__)
    for d in paths:
        print("\n".join(table(Path(d))))


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(sys.argv[1:]), "probe_table"))
