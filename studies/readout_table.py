"""Train-and-sweep read-outs of an ensemble, per network (nothing is re-solved).

Usage: python studies/readout_table.py STUDY_DIR [STUDY_DIR ...] > table.md
For a study of the train_sweep program: per seed, the recovered energy after each training
cycle (EA L_f), then per sweep level the read-out (metrics.json `readout`: the largest
displacement change of the recovered state from the trained one, L_f), and the mechanism
measures of the trained state (plastic elongation, links, joint ends released: those the
states have). A memory of the training level is a read-out at round-off up to it and not
above.
"""
import sys
from pathlib import Path

from fenics_fiber.exits import report_errors
from fenics_fiber.io.files import read_json
from fenics_fiber.io.study_files import read_study

MEASURES = ("plastic_elongation", "links", "links_broken", "joint_ends_released")


def trained_state(results: dict, cycles: int) -> dict:
    """The last state of the last training cycle's recovery."""
    ends = [s for s in results["states"] if s["phase"] == "recovery"
            and s.get("stage") == "train" and s.get("cycle") == cycles]
    return ends[-1]


def main(paths):
    for path in map(Path, paths):
        doc = read_study(path)
        load = doc["scene"]["load"]
        levels = sorted(load["levels"])
        print(f"\n{path.name} (trained {load['cycles']} x at {load['train_level']:g})\n")
        rows = []
        for seed in doc["completed_seeds"]:
            res = read_json(path / f"seed_{seed}" / "results.json", "results")
            met = read_json(path / f"seed_{seed}" / "metrics.json", "metrics")
            trained = trained_state(res, load["cycles"])
            keys = [m for m in MEASURES if m in trained]
            sweep = {round(r["level"], 6): r for r in met["readout"]["sweep"]}
            rows.append((seed, [t["energy"] for t in met["readout"]["training"]],
                         {m: trained[m] for m in keys},
                         [sweep[round(lv, 6)]["max_displacement"] for lv in levels]))
        names = list(rows[0][2])
        print("| seed | energy after training cycles | "
              + "".join(f"trained {m.replace('_', ' ')} | " for m in names)
              + "".join(f"read-out at {lv:.0%} | " for lv in levels))
        print("|---" * (2 + len(names) + len(levels)) + "|")
        for seed, energy, measures, readout in rows:
            print(f"| {seed} | " + ", ".join(f"{e:.3g}" for e in energy) + " | "
                  + "".join(f"{v:.4g} | " for v in measures.values())
                  + "".join(f"{r:.2g} | " for r in readout))


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(sys.argv[1:]), "readout_table"))
