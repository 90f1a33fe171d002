"""Cross-links of a formation study, per level (nothing is re-solved).

Usage: python studies/link_counts.py STUDY_DIR [STUDY_DIR ...] > table.md
For each study and level, mean +- standard error over the seeds of: the links at the
contracted state, the links at the end of the recovery, the links that formed during the
recovery, the links broken during it, the strain energy and the largest displacement after
recovery (EA L_f, L_f); and how many recovered states are flagged (of all seeds).
"""
import sys
from pathlib import Path

import numpy as np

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
            start, end = branch[0], branch[-1]
            rows.setdefault(level, []).append((
                contracted[round(level, 4)]["links"], end["links"],
                end["links_formed"] - start["links_formed"],
                end["links_broken"] - start["links_broken"], end["energy"],
                end["max_displacement"], end["flagged"]))
    return rows


def main(paths):
    for path in map(Path, paths):
        print(f"\n{path.name}\n")
        print("| level | links contracted | links recovered | formed in recovery | broken in "
              "recovery | energy recovered | max displacement recovered | flagged |")
        print("|---|---|---|---|---|---|---|---|")
        for level, r in sorted(per_level(path).items()):
            c = list(zip(*r))
            print(f"| {level:.2f} | " + " | ".join(mean_sem(x) for x in c[:6])
                  + f" | {sum(c[6])} of {len(r)} |")


if __name__ == "__main__":
    main(sys.argv[1:])
