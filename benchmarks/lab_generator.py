"""The lab generator against the lab's own runs, stage by stage and after the crop, and both
generators' cut networks against the lab's networks.

1. Stages: the network report's `lab_stages` of 8 seeds of `network.generator = "lab"` (the
   whole square, lab units) against data/lab-networks/stage_statistics.json (the lab's code
   in Octave, seeds 1001-1005): per stage and statistic, ours min-max against the lab's
   min-max, how many of ours lie in the lab's range widened by 10% of its width on each side,
   and z, the difference of the seed means over its standard error (Welch).
2. Crop: the same networks scaled and cropped to 23 L_f (uncut) against the lab's 8 measured
   networks (LAB_RANGES) and crop_statistics.json (seeds 1001-1005, with z).
3. Cut: both generators' networks after the inclusion cut against the lab's ranges.
4. --ablation: each quirk of the lab's code switched off in turn (fenics_fiber.network.lab.
   rules.Quirks), and the statistics that move (|z| > 3 against all quirks on).

Prints tables and writes OUT/lab_generator.json. Usage:
python benchmarks/lab_generator.py [--out DIR] [--seeds S ...] [--jobs J] [--ablation]
"""
import argparse
import json
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from fenics_fiber import load_scene
from fenics_fiber.network.cut import cut_inclusion, scene_network
from fenics_fiber.network.graph import NetworkError
from fenics_fiber.network.lab import lab_network
from fenics_fiber.network.lab.rules import LAB, Quirks
from fenics_fiber.network.statistics import statistics

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data" / "lab-networks"
STAGES = ["init", "round1", "round2", "round3", "round4", "round5", "branch"]
STAGE_KEYS = ["mean", "median", "std/mean", "p05/mean", "min", "max", "triangles_per_node",
              "nodes_outside_square", "accepted_moves", "accepted_uphill_moves",
              "accepted_swaps", "swap_passes", "swap_skip_threshold"]
# the criteria: these at every stage, triangles from round 2, swaps in every round
CHECKED = {"mean", "median", "std/mean", "p05/mean"}
# measured on 8 networks of the lab's generator (23 L_f square, mean segment length 1)
LAB_RANGES = {"nodes_per_Lf2": (1.7, 3.4), "mean_connectivity": (3.32, 3.37),
              "length_std": (0.61, 0.78), "length_median": (0.81, 0.90),
              "length_p05": (0.20, 0.28), "length_min": (0.010, 0.041),
              "length_max": (5.4, 8.6), "fraction_below_0.2": (0.025, 0.049),
              "triangles_per_node": (0.038, 0.088), "interior_degree2_nodes": (14, 34),
              "attachment_nodes": (4, 20), "lab_units_per_Lf": (0.43, 0.62)}
CROP_CHECKED = ["length_std", "length_p05", "length_min", "triangles_per_node",
                "nodes_per_Lf2"]
CROP_JSON_KEYS = {"length_std": "std", "length_median": "median", "length_p05": "p05",
                  "length_min": "min", "length_max": "max",
                  "fraction_below_0.2": "frac_below_0_2",
                  "triangles_per_node": "triangles_per_node", "nodes_per_Lf2": "nodes_per_Lf2",
                  "mean_connectivity": "conn", "lab_units_per_Lf": "lab_units_per_Lf"}


def stage_value(stage: dict, key: str):
    """A statistic of one stage; "a/b" is a ratio."""
    top, _, below = key.partition("/")
    if top not in stage:
        return None
    return stage[top] / stage[below] if below else stage[top]


def row(net) -> dict:
    """The compared statistics of one network (cropped, and cut or not)."""
    st = statistics(net)
    L = st["segment_length"]
    return {"nodes_per_Lf2": st["n_nodes"] / net.domain_size**2,
            "mean_connectivity": st["mean_connectivity"], "length_std": L["std"],
            "length_median": L["median"], "length_p05": L["p05"], "length_min": L["min"],
            "length_max": L["max"], "fraction_below_0.2": L["fraction_below_0.2"],
            "triangles_per_node": st["triangles_per_node"],
            "interior_degree2_nodes": st["interior_degree2_nodes"],
            "attachment_nodes": st["n_attachment_nodes"],
            "lab_units_per_Lf": net.report.get("scale_network_units_per_Lf")}


def lab_run(job) -> dict:
    """One seed of the lab generator (quirk `off` switched off): its stages, its crop row and
    its cut row, with the generation time."""
    seed, off = job
    s = load_scene(ROOT / "scenes" / "paper.toml", ["network.generator='lab'",
                                                    f"network.seed={seed}"])
    quirks = replace(LAB, **{off: False}) if off else LAB
    t0 = time.perf_counter()
    net = lab_network(s.network, quirks)
    seconds = time.perf_counter() - t0
    try:
        cut = row(cut_inclusion(net, s.inclusion.diameter, s.network.min_segment,
                                s.inclusion.centers))
    except NetworkError as err:                 # e.g. no fiber crosses the inclusion's circle
        cut = {"error": str(err)}
    return {"seed": seed, "seconds": seconds, "stages": net.report["lab_stages"],
            "crop": row(net), "cut": cut}


def cut_rows(scene_file: str, overrides: list, seeds: list) -> list:
    """Cut rows of a scene's networks (the annealing generator, the lab's files)."""
    rows = []
    for seed in seeds:
        s = load_scene(ROOT / "scenes" / scene_file, overrides + [f"network.seed={seed}"])
        t0 = time.perf_counter()
        net = scene_network(s)
        rows.append({"seed": seed, "seconds": time.perf_counter() - t0, **row(net)})
    return rows


def z_score(ours: list, theirs: list) -> float:
    """Difference of the means over its standard error (Welch); 0 when both are constant."""
    a, b = np.asarray(ours, float), np.asarray(theirs, float)
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    return float((a.mean() - b.mean()) / se) if se > 0 else 0.0


def stage_table(runs: list, lab: dict) -> list:
    """Per stage and statistic: ours and the lab's ranges, how many inside the widened range,
    z, and whether the issue's criteria check it."""
    out = []
    for stage in STAGES:
        for key in STAGE_KEYS:
            theirs = [stage_value(lab[s][stage], key) for s in lab]
            ours = [stage_value(r["stages"][stage], key) for r in runs]
            if None in theirs or None in ours:
                continue
            lo, hi = min(theirs), max(theirs)
            w = 0.1 * (hi - lo)
            checked = key in CHECKED or (key == "triangles_per_node" and stage not in
                                         ("init", "round1")) or key == "accepted_swaps"
            out.append({"stage": stage, "statistic": key, "lab": [lo, hi],
                        "ours": [min(ours), max(ours)],
                        "inside": sum(lo - w <= v <= hi + w for v in ours), "n": len(ours),
                        "z": z_score(ours, theirs), "checked": checked})
    return out


def crop_table(runs: list, lab_crop: dict) -> list:
    """The cropped networks' statistics against the lab's 8 and the 5 of crop_statistics.json."""
    out = []
    for key, jkey in CROP_JSON_KEYS.items():
        ours = [r["crop"][key] for r in runs]
        five = [lab_crop[s][jkey] for s in lab_crop]
        lo, hi = LAB_RANGES[key]
        out.append({"statistic": key, "lab8": [lo, hi], "lab5": [min(five), max(five)],
                    "ours": [min(ours), max(ours)],
                    "inside": sum(lo <= v <= hi for v in ours), "n": len(ours),
                    "z": z_score(ours, five), "checked": key in CROP_CHECKED})
    return out


def ablation(runs_on: list, runs_off: dict) -> dict:
    """Per quirk: the final-stage, per-round swap and crop statistics whose seed means move
    by |z| > 3 when it is switched off."""
    def features(r):
        f = {f"branch {k}": stage_value(r["stages"]["branch"], k) for k in STAGE_KEYS}
        f |= {f"round{j} accepted_swaps": r["stages"][f"round{j}"]["accepted_swaps"]
              for j in range(1, 6)}
        f |= {"init dropped_at_clean_up": r["stages"]["init"]["dropped_at_clean_up"],
              "init repair_fibers": r["stages"]["init"]["repair_fibers"],
              "round5 stale_stored_rows": r["stages"]["round5"]["stale_stored_rows"]}
        return f | {f"crop {k}": v for k, v in r["crop"].items() if k in CROP_JSON_KEYS}
    on = [features(r) for r in runs_on]
    out = {}
    for quirk, runs in runs_off.items():
        off = [features(r) for r in runs]
        moved = {}
        for k in on[0]:
            a, b = [f[k] for f in off], [f[k] for f in on]
            if None in a or None in b:
                continue
            z = z_score(a, b)
            if abs(z) > 3:
                moved[k] = {"z": z, "on": float(np.mean(b)), "off": float(np.mean(a))}
        out[quirk] = moved
    return out


def fmt(lo, hi) -> str:
    return f"{lo:.4g}-{hi:.4g}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(1001, 1009)))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--ablation", action="store_true")
    args = ap.parse_args()
    lab = json.loads((DATA / "stage_statistics.json").read_text())["seeds"]
    lab_crop = json.loads((DATA / "crop_statistics.json").read_text())["seeds"]
    jobs = [(seed, None) for seed in args.seeds]
    if args.ablation:
        jobs += [(seed, q) for q in Quirks.names() for seed in args.seeds]
    with Pool(args.jobs) as pool:
        done = pool.map(lab_run, jobs)
    runs = done[:len(args.seeds)]
    off = {q: done[len(args.seeds) * (1 + k):len(args.seeds) * (2 + k)]
           for k, q in enumerate(Quirks.names())} if args.ablation else {}

    stages = stage_table(runs, lab)
    print("## Stages (whole square, lab units): ours over seeds "
          f"{args.seeds[0]}-{args.seeds[-1]}, the lab's over 1001-1005")
    print("| stage | statistic | lab | ours | inside lab +-10% | z | criterion |")
    print("|---|---|---|---|---|---|---|")
    for r in stages:
        print(f"| {r['stage']} | {r['statistic']} | {fmt(*r['lab'])} | {fmt(*r['ours'])} | "
              f"{r['inside']}/{r['n']} | {r['z']:+.1f} | {'yes' if r['checked'] else ''} |")
    met = [r for r in stages if r["checked"]]
    print(f"criteria: {sum(r['inside'] == r['n'] for r in met)} of {len(met)} (stage, "
          f"statistic) with every seed inside; {sum(r['inside'] for r in met)} of "
          f"{sum(r['n'] for r in met)} values inside; |z| > 3 in "
          f"{sum(abs(r['z']) > 3 for r in met)}")

    crop = crop_table(runs, lab_crop)
    print("\n## Crop (23 L_f square, mean segment length 1, uncut)")
    print("| statistic | lab, 8 seeds | lab, 1001-1005 | ours | inside lab's 8 | z (vs the 5) "
          "| criterion |")
    print("|---|---|---|---|---|---|---|")
    for r in crop:
        print(f"| {r['statistic']} | {fmt(*r['lab8'])} | {fmt(*r['lab5'])} | "
              f"{fmt(*r['ours'])} | {r['inside']}/{r['n']} | {r['z']:+.1f} | "
              f"{'>= 7 of 8' if r['checked'] else ''} |")

    groups = {"lab's networks (data/)": cut_rows("paper-lab.toml", [], [1001, 1002, 1004, 1005]),
              "lab generator": [r["cut"] | {"seed": r["seed"]} for r in runs],
              "annealing generator": cut_rows("paper.toml", [], list(range(1, 9)))}
    print("\n## Cut (the inclusion cut applied): min-max (how many inside the lab's range)")
    print("| statistic | lab, 8 seeds | " + " | ".join(groups) + " |")
    print("|---" * (2 + len(groups)) + "|")
    for key, (lo, hi) in LAB_RANGES.items():
        cells = []
        for rows in groups.values():
            vals = [r[key] for r in rows if r.get(key) is not None]
            cells.append(f"{min(vals):.3g}-{max(vals):.3g} ({sum(lo <= v <= hi for v in vals)}"
                         f"/{len(rows)})" if vals else "-")
        print(f"| {key} | {lo:g}-{hi:g} | " + " | ".join(cells) + " |")
    for r in groups["lab generator"]:
        if "error" in r:
            print(f"lab generator seed {r['seed']}: {r['error']}")
    t = [r["seconds"] for r in runs]
    print(f"\nlab generator: {min(t):.1f}-{max(t):.1f} s per 23 L_f network ({args.jobs} "
          "process(es) at once)")

    moved = ablation(runs, off) if args.ablation else {}
    if moved:
        print("\n## Ablation: statistics whose seed mean moves (|z| > 3) with the quirk off")
        print("| quirk off | moved (on -> off, z) |")
        print("|---|---|")
        for q, m in moved.items():
            print(f"| {q} | " + ("; ".join(f"{k} {v['on']:.4g} -> {v['off']:.4g} "
                                          f"({v['z']:+.0f})" for k, v in m.items()) or "none")
                  + " |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "lab_generator.json").write_text(json.dumps(
        {"seeds": args.seeds, "stages": stages, "crop": crop, "cut": groups,
         "seconds": t, "ablation": moved, "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
