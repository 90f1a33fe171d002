"""Cycles on an ensemble: per level and cycle, what each recovery leaves (nothing is re-solved).

Usage: python studies/cycles_table.py STUDY_DIR [STUDY_DIR ...] > table.md
For a study of the cycles program (load.program = "cycles"), per level and cycle: mean ±
standard error over the seeds of the energy after the recovery (EA L_f), of ξ within 2 L_f
after it (L_f, from metrics.json), of each mechanism's measures after it (plastic elongation,
L_f; links, links broken, joint ends released: counts; those the states have), the largest
change over the seeds of the energy and of those measures from cycle 1's, and how many
recovered states are flagged.
"""
import sys
from pathlib import Path

import numpy as np

from fenics_fiber.exits import report_errors
from fenics_fiber.io.files import read_json
from fenics_fiber.io.study_files import read_study


def mean_sem(values) -> str:
    v = np.asarray(values, float)
    sem = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
    return f"{v.mean():.3g} ± {sem:.2g}"


def recovered(doc: dict, level: float, cycle: int) -> dict | None:
    """The last state of one cycle's recovery from `level`."""
    ends = [s for s in doc["states"] if s["phase"] == "recovery" and s["level"] == level
            and s.get("cycle", 1) == cycle]
    return ends[-1] if ends else None


def xi_after(metrics: dict, level: float, cycle: int) -> float | None:
    """ξ(2 L_f) of that cycle's recovered state (metrics.json)."""
    levels = metrics["levels"] if cycle == 1 else next(
        (c["levels"] for c in metrics.get("cycles", []) if c["cycle"] == cycle), [])
    row = next((lv for lv in levels if abs(lv["level"] - level) < 1e-9), None)
    if row is None or row["recovered"] is None:
        return None
    return row["recovered"]["psi2"]["region_total"]["2.0"]


MEASURES = ("plastic_elongation", "links", "links_broken", "joint_ends_released")


def rows(study: Path):
    """(level, cycle, energies, xis, {measure: values}, flagged, largest changes from cycle
    1 of the energy and of the measures, seeds)."""
    doc = read_study(study)
    n = doc["scene"]["load"]["cycles"]
    seeds = doc["completed_seeds"]
    runs = {s: (read_json(study / f"seed_{s}" / "results.json", "results"),
                read_json(study / f"seed_{s}" / "metrics.json", "metrics")) for s in seeds}
    for level in sorted(doc["scene"]["load"]["levels"]):
        first = {s: recovered(r, level, 1) for s, (r, _) in runs.items()}
        for k in range(1, n + 1):
            ends = {s: recovered(r, level, k) for s, (r, _) in runs.items()}
            if any(e is None for e in ends.values()):
                continue
            keys = [m for m in MEASURES if m in first[seeds[0]]]
            xis = [xi_after(m, level, k) for _, m in runs.values()]
            change = [max(abs(ends[s][key] - first[s][key]) for s in seeds)
                      for key in ("energy", *keys)]
            yield (level, k, [e["energy"] for e in ends.values()], xis,
                   {m: [e[m] for e in ends.values()] for m in keys},
                   sum(e["flagged"] for e in ends.values()), change, len(seeds))


def main(paths):
    for path in map(Path, paths):
        print(f"\n{path.name}\n")
        header = False
        for level, k, energy, xi, measures, flagged, change, n in rows(path):
            if not header:
                names = ", ".join(m.replace("_", " ") for m in measures)
                print("| level | cycle | energy after recovery | ξ(2 L_f) after recovery | "
                      + "".join(f"{m.replace('_', ' ')} | " for m in measures)
                      + f"largest change from cycle 1: energy{', ' + names if names else ''}"
                      " | flagged |")
                print("|---" * (5 + len(measures)) + "|---|")
                header = True
            print(f"| {level:.2f} | {k} | {mean_sem(energy)} | {mean_sem(xi)} | "
                  + "".join(f"{mean_sem(v)} | " for v in measures.values())
                  + ", ".join(f"{c:.1e}" for c in change) + f" | {flagged} of {n} |")


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(sys.argv[1:]), "cycles_table"))
