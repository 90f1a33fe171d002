"""Two inclusions at several centre distances, against each inclusion alone.

Usage:
  python studies/two_inclusions.py run OUT [--ranks K]    # the studies (reused when done)
  python studies/two_inclusions.py table OUT              # markdown table; OUT/table.json

For each centre distance d (L_f), the inclusions sit at (-d/2, 0) and (d/2, 0) of the paper's
networks (scenes/two-inclusions.toml, levels 30% and 60%). Four studies per distance:
`together` (contracted and recovered together), `in_order` (inclusion 1 then 2, both ways),
and `alone1`, `alone2` (one inclusion at either position). The table compares, on the seeds
complete in all four (a position without a node inside the disk has no attachment points and
that seed fails), the metrics around each inclusion with the same inclusion alone (mean and
standard error over seeds of the difference), the matrix between them (band) against the
control bands beyond them, and the net force the matrix exerts on each fixed inclusion.
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from fenics_fiber.exits import report_errors
from fenics_fiber.io.files import read_json
from fenics_fiber.io.study_files import StudyError

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "two-inclusions.toml"
DISTANCES = (3.0, 4.5, 6.0, 12.0)
CASES = {"together": [], "in_order": ["load.contract_order=listed",
                                      "load.recover_order=listed"]}


def studies(d: float) -> dict:
    """name -> the --set overrides of the four studies at centre distance d."""
    a, b = [-d / 2, 0.0], [d / 2, 0.0]
    out = {f"d{d:g}_{k}": [f"inclusion.centers=[{a}, {b}]"] + v for k, v in CASES.items()}
    out[f"d{d:g}_alone1"] = [f"inclusion.centers=[{a}]"]
    out[f"d{d:g}_alone2"] = [f"inclusion.centers=[{b}]"]
    return out


def run(out: Path, ranks: int):
    """Every study (fenics-fiber study reuses the seeds already complete)."""
    for d in DISTANCES:
        for name, sets in studies(d).items():
            cmd = ["mpirun", "--allow-run-as-root", "-n", str(ranks), sys.executable, "-m",
                   "fenics_fiber.cli", "study", str(SCENE), "--set", "output.xdmf=false"]
            for s in sets:
                cmd += ["--set", s]
            print(" ".join(cmd[6:]), flush=True)
            p = subprocess.run(cmd + ["--out", str(out / name)], capture_output=True, text=True)
            print(p.stdout.strip().splitlines()[-1] if p.stdout.strip() else p.stderr[-300:],
                  flush=True)


def _metrics(study: Path) -> dict:
    """seed -> metrics.json of the complete seeds of a study."""
    doc = read_json(study / "study.json", "study")
    return {s: read_json(study / f"seed_{s}" / "metrics.json", "metrics")
            for s in doc["completed_seeds"]}


def _level(doc: dict, level: float, inclusion: int = 1) -> dict:
    levels = doc["levels"] if inclusion == 1 else next(
        i["levels"] for i in doc["inclusions"] if i["inclusion"] == inclusion)
    return next(lv for lv in levels if abs(lv["level"] - level) < 1e-9)


def _net_force(study: Path, seed: int, level: float) -> float:
    """|F| on inclusion 2 at the state where both are contracted to `level` (EA units)."""
    doc = read_json(study / f"seed_{seed}" / "results.json", "results")
    at = [s for s in doc["states"] if s["phase"] == "contraction"
          and all(abs(e - level) < 1e-9 for e in s["inclusion_strains"])]
    return float(np.hypot(*at[-1]["inclusion_forces"][1]))


def _stat(values) -> dict:
    """Mean, standard error and count of the finite values (None: a band without segments)."""
    v = np.array([np.nan if x is None else x for x in values], float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"mean": None, "sem": None, "n": 0}
    return {"mean": float(v.mean()), "sem": float(v.std(ddof=1) / np.sqrt(len(v)))
            if len(v) > 1 else 0.0, "n": int(len(v))}


def compare(out: Path, d: float, case: str, level: float) -> dict | None:
    """The comparison of one distance, case and level over the common seeds."""
    names = studies(d)
    two, alone = _metrics(out / f"d{d:g}_{case}"), [_metrics(out / f"d{d:g}_alone{k}")
                                                    for k in (1, 2)]
    seeds = sorted(set(two) & set(alone[0]) & set(alone[1]))
    if len(seeds) < 2:
        return None
    row = {"distance": d, "case": case, "level": level, "seeds": seeds,
           "overrides": names[f"d{d:g}_{case}"]}
    for k in (1, 2):
        for phase, key in (("contracted", "psi1"), ("recovered", "psi2")):
            mine = [_level(two[s], level, k)[phase] for s in seeds]
            ref = [_level(alone[k - 1][s], level)[phase] for s in seeds]
            if any(x is None for x in mine + ref):
                continue
            xi = [m[key]["region_total"]["2.0"] for m in mine]
            xi0 = [r[key]["region_total"]["2.0"] for r in ref]
            row[f"inclusion{k}_{phase}"] = {
                "xi": _stat(xi), "xi_alone": _stat(xi0),
                "xi_difference": _stat(np.subtract(xi, xi0)),
                "tension_fraction_difference": _stat(
                    [m["tension_fraction"]["2.0"] - r["tension_fraction"]["2.0"]
                     for m, r in zip(mine, ref)]),
                "flagged": sum(m["flagged"] for m in mine)}
    for phase in ("contracted", "recovered"):
        band = [_level(two[s], level)[phase] for s in seeds]
        if any(b is None for b in band):
            continue
        row[f"between_{phase}"] = {
            f"{where}_{key}": _stat([b["between"]["1-2"][where][key] for b in band])
            for where in ("band", "control") for key in ("S_axis", "tension_fraction", "xi")}
    ref = [two[s]["reference"]["between"]["1-2"] for s in seeds]
    row["between_reference"] = {f"{w}_S_axis": _stat([r[w]["S_axis"] for r in ref])
                                for w in ("band", "control")}
    row["net_force_inclusion2"] = _stat([_net_force(out / f"d{d:g}_{case}", s, level)
                                         for s in seeds])
    return row


def _f(s: dict, seeds: int = 0) -> str:
    """mean ± sem, with the count where fewer seeds than `seeds` have a value."""
    if s["n"] == 0:
        return "-"
    return f"{s['mean']:.3g} ± {s['sem']:.2g}" + (f" (n {s['n']})" if s["n"] < seeds else "")


def table(out: Path):
    rows = [r for d in DISTANCES for case in CASES for level in (0.3, 0.6)
            if all((out / f"d{d:g}_{k}" / "study.json").exists()
                   for k in (case, "alone1", "alone2"))
            and (r := compare(out, d, case, level)) is not None]
    if not rows:
        raise StudyError(f"{out}: no finished two-inclusion studies (run "
                         f"`python studies/two_inclusions.py run {out}` first)")
    (out / "table.json").write_text(json.dumps(rows, indent=1))
    print("| d | case | level | seeds | xi(2) incl. 1 − alone | xi(2) incl. 2 − alone | "
          "xi(2) alone (1, 2) | S band / control (ref) | S band / control | tension band / "
          "control | |F| on incl. 2 (EA) | xi(2) recovered − alone |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        c1, c2 = r.get("inclusion1_contracted"), r.get("inclusion2_contracted")
        b, ref = r.get("between_contracted"), r["between_reference"]
        rec = [r.get(f"inclusion{k}_recovered") for k in (1, 2)]
        n = len(r["seeds"])
        print(f"| {r['distance']:g} | {r['case']} | {r['level']:.0%} | {n} | "
              f"{_f(c1['xi_difference'])} | {_f(c2['xi_difference'])} | "
              f"{c1['xi_alone']['mean']:.3g}, {c2['xi_alone']['mean']:.3g} | "
              f"{_f(ref['band_S_axis'], n)} / {_f(ref['control_S_axis'], n)} | "
              f"{_f(b['band_S_axis'], n)} / {_f(b['control_S_axis'], n)} | "
              f"{_f(b['band_tension_fraction'], n)} / {_f(b['control_tension_fraction'], n)} | "
              f"{_f(r['net_force_inclusion2'])} | "
              + ", ".join(_f(x["xi_difference"]) if x else "-" for x in rec) + " |")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("run", "table"))
    ap.add_argument("out", type=Path)
    ap.add_argument("--ranks", type=int, default=2)
    a = ap.parse_args(argv)
    run(a.out, a.ranks) if a.what == "run" else table(a.out)


if __name__ == "__main__":
    sys.exit(report_errors(lambda: main(sys.argv[1:]), "two_inclusions"))
