"""The numbers of docs/reproduction.md, from study directories (nothing is re-solved).

Usage: python studies/reproduction_table.py LABEL=STUDY_DIR [LABEL=STUDY_DIR ...] > table.md
One table, a column per study (e.g. one per network generator on the same load path), a row
per claim and quantity; a quantity a study does not have (other levels) is left blank. Each
value is the mean +- standard error over the study's seeds; see docs/metrics.md.
"""
import sys
from pathlib import Path

import numpy as np

from fenics_fiber.exits import report_errors
from fenics_fiber.io.files import read_json
from fenics_fiber.io.results import lookup
from fenics_fiber.io.study_files import read_study


def arr(x):
    return np.array([np.nan if v is None else v for v in x], dtype=float)


class S:
    def __init__(self, d):
        self.dir = Path(d)
        self.doc = read_study(self.dir)
        self.r = arr(self.doc["r"])
        self.levels = {round(lv["level"], 4): lv for lv in self.doc["levels"]}

    def v(self, level, path, fmt="{:.3g}"):
        node = lookup(self.levels.get(round(level, 4)), path)
        if node is None or node.get("mean") is None:
            return "undefined"
        return (fmt + " ± " + fmt).format(node["mean"], node["sem"] or 0.0)

    def profile(self, level, path):
        return arr(lookup(self.levels[round(level, 4)], path)["mean"])

    def seed_metrics(self) -> list:
        """Each completed seed's metrics.json, checked."""
        return [read_json(self.dir / f"seed_{seed}" / "metrics.json", "metrics")
                for seed in self.doc["completed_seeds"]]

    def path_at(self, level, eps, key="tension_fraction"):
        path = self.levels[round(level, 4)]["recovery_path"]
        most = max(p[key]["n"] for p in path)      # the record marks every seed passes
        p = min((p for p in path if p[key]["n"] == most), key=lambda p: abs(p["eps_r"] - eps))
        return f"{p[key]['mean']:.2f} ± {p[key]['sem']:.2f} (eps_r {p['eps_r']:.2f})"


def _drop(r, psi1):
    """1 - psi1 at the first bin beyond 2 L_f over its largest value."""
    return 1 - psi1[np.searchsorted(r, 2.0)] / np.nanmax(psi1)


def rows(s: S) -> list[str]:
    """Markdown rows `| claim | quantity | value |` of one study."""
    lv = sorted(s.levels)
    top, mid = lv[-1], min(lv, key=lambda x: abs(x - 0.21))
    out = []
    drops = [_drop(s.r, s.profile(e, "contracted.psi1.profile")) for e in lv]
    out.append(f"| psi1 falls > 85% beyond 2 L_f | 1 − psi1(2.25)/max psi1, min and max over "
               f"levels | {100 * min(drops):.0f}% … {100 * max(drops):.0f}% |")
    meet = [min(_drop(s.r, arr(lv["contracted"]["psi1"]["profile"])) for lv in m["levels"])
            for m in s.seed_metrics()]
    out.append(f"| psi1 falls > 85% beyond 2 L_f | networks where it holds at every level; the "
               f"smallest fall of each network | {sum(x > 0.85 for x in meet)} of {len(meet)}; "
               f"{min(meet):.0%} … {max(meet):.0%} |")
    picks = sorted({lv[0], mid, top})
    for e in picks:
        out.append(f"| dpsi > 0, grows with eps_r | dpsi_r(2 L_f) after recovery from "
                   f"{e:.0%} | {s.v(e, 'recovered.dpsi.region_mean.2.0')} |")
    ref = arr(s.doc["reference"]["dSdr"]["mean"])
    for e in (mid, top):
        g = s.profile(e, "contracted.dSdr")
        out.append(f"| \\|dS/dr\\| peaks within 2 L_f, none beyond 4 | contracted {e:.0%}: "
                   f"peak position; peak value; mean over r > 4 L_f (the unloaded network's) | "
                   f"{s.r[np.nanargmax(g)]:.2f} ({s.r[np.nanargmax(ref)]:.2f}); "
                   f"{np.nanmax(g):.2f} ({np.nanmax(ref):.2f}); {np.nanmean(g[s.r > 4]):.3f} "
                   f"({np.nanmean(ref[s.r > 4]):.3f}) |")
    out.append(f"| tension 55% → 35% → 47% during recovery from 60% | L_eff/L_t (2 L_f) at "
               f"{top:.0%} / 21% / 0 | {s.path_at(top, top)} / {s.path_at(top, 0.21)} / "
               f"{s.path_at(top, 0.0)} |")
    for e in picks:
        out.append(f"| after recovery rho, chi, xi grow with eps_r | from {e:.0%}: xi(2 L_f); "
                   f"rho/rho_ref; chi (L_f²) | {s.v(e, 'recovered.psi2.region_total.2.0')}; "
                   f"{s.v(e, 'recovered.rho.2.0', '{:.6f}')}; {s.v(e, 'recovered.chi.2.0')} |")
    ks = [f"{e:.2f}: {s.v(e, 'recovered.k_normalised.2.0', '{:.2f}')}" for e in lv]
    out.append(f"| k < 0 up to ~21%, k > 0 above (recovered) | k/k_max by level | "
               f"{'; '.join(ks)} |")
    for e in picks:
        out.append(f"| contraction densifies | rho/rho_ref (2 L_f) at {e:.0%} | "
                   f"{s.v(e, 'contracted.rho.2.0', '{:.4f}')} |")
    ks = [f"{e:.2f}: {s.v(e, 'contracted.k_normalised.2.0', '{:.2f}')}" for e in lv]
    out.append(f"| contraction softens, then stiffens above 50% (S1d) | k/k_max by level "
               f"(contracted) | {'; '.join(ks)} |")
    for h in ("1.0", "0.5"):
        out.append(f"| size effect: same trends for h = {h} | xi(h), L_eff/L_t after recovery "
                   f"from {top:.0%} | {s.v(top, f'recovered.psi2.region_total.{h}')}; "
                   f"{s.v(top, f'recovered.tension_fraction.{h}', '{:.2f}')} |")
    flagged = sum((lookup(x, "recovered.flagged") or {}).get("count", 0)
                  for x in s.levels.values())
    out.append(f"| certificate | recovered states flagged (not certified stable) | "
               f"{flagged} of {sum(x['n_seeds']['recovered'] for x in s.levels.values())} |")
    return out


def main():
    studies = [a.split("=", 1) for a in sys.argv[1:]]
    if not studies or any(len(x) != 2 for x in studies):
        sys.exit(__doc__.splitlines()[2])
    columns, keys = [], []
    for label, d in studies:
        s = S(d)
        print(f"- {label}: `{d}`, seeds {s.doc['completed_seeds']}, levels {sorted(s.levels)}")
        column = {}
        for line in rows(s):
            claim, quantity, value = (c.strip() for c in line.strip("|").rsplit(" | ", 2))
            column[(claim, quantity)] = value
            if (claim, quantity) not in keys:
                keys.append((claim, quantity))
        columns.append(column)
    print()
    print("| claim | quantity | " + " | ".join(label for label, _ in studies) + " |")
    print("|---" * (2 + len(studies)) + "|")
    for key in keys:
        print(f"| {key[0]} | {key[1]} | " + " | ".join(c.get(key, "") for c in columns) + " |")


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(), "reproduction_table"))
