"""Cross-links and released joint ends of a formation or rupture study, per level (nothing is
re-solved).

Usage: python studies/link_counts.py STUDY_DIR [STUDY_DIR ...] > table.md
For each study and level, mean +- standard error over the seeds of: the links at the
contracted state, the links at the end of the recovery, the links that formed during the
recovery, the links broken during it, the strain energy and the largest displacement after
recovery (EA L_f, L_f); the joint ends released at the contracted state and after recovery
(rupture applies_to = "all"); and how many recovered states are flagged (of all seeds). Then,
per seed, the eps_r of the contraction's first joint release.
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


def per_level(study: Path) -> dict:
    """level -> lists over seeds of (contracted links, recovered links, formed and broken
    during recovery, energy, max displacement, flagged)."""
    rows = {}
    for seed in read_study(study)["completed_seeds"]:
        doc = read_json(study / f"seed_{seed}" / "results.json", "results")
        states = doc["states"]
        # the last contraction state at each load: after the events there
        contracted = {round(s["eps_r"], 4): s for s in states if s["phase"] == "contraction"}
        for rec in doc["recoveries"]:
            level = rec["level"]
            branch = [s for s in states if s["phase"] == "recovery" and s["level"] == level]
            if rec["status"] != "complete" or not branch:
                continue
            start, end, top = branch[0], branch[-1], contracted[round(level, 4)]
            rows.setdefault(level, []).append((
                top["links"], end["links"],
                end["links_formed"] - start["links_formed"],
                end["links_broken"] - start["links_broken"], end["energy"],
                end["max_displacement"], top.get("joint_ends_released", 0),
                end.get("joint_ends_released", 0), end["flagged"]))
    return rows


def first_releases(study: Path) -> dict:
    """seed -> the eps_r of the first joint release in the contraction (None: none)."""
    out = {}
    for seed in read_study(study)["completed_seeds"]:
        doc = read_json(study / f"seed_{seed}" / "results.json", "results")
        loads = [s["eps_r"] for s in doc["states"] if s["phase"] == "contraction"
                 and s.get("joint_ends_released", 0) > 0]
        out[seed] = min(loads) if loads else None
    return out


def main(paths):
    for path in map(Path, paths):
        print(f"\n{path.name}\n")
        print("| level | links contracted | links recovered | formed in recovery | broken in "
              "recovery | energy recovered | max displacement recovered | joint ends released "
              "contracted | ... recovered | flagged |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for level, r in sorted(per_level(path).items()):
            c = list(zip(*r))
            print(f"| {level:.2f} | " + " | ".join(mean_sem(x) for x in c[:8])
                  + f" | {sum(c[8])} of {len(r)} |")
        first = first_releases(path)
        if any(v is not None for v in first.values()):
            print("\nfirst joint release in the contraction, eps_r: " + ", ".join(
                f"seed {k} {'none' if v is None else f'{v:.3f}'}" for k, v in first.items()))


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(sys.argv[1:]), "link_counts"))
