"""The lab generator (network.generator = "lab") against the lab's own networks: statistics of
8 seeds on the 23 L_f square next to the ranges measured on 8 networks of the lab's code
(Octave, its shipped parameters), and the generation time. Prints a table and writes
OUT/lab_generator.json. Usage: python benchmarks/lab_generator.py [--out DIR] [--lab-size S]
"""
import argparse
import json
import time
from pathlib import Path

from fenics_fiber import scene
from fenics_fiber.network.cut import scene_network
from fenics_fiber.network.graph import NetworkError
from fenics_fiber.network.statistics import statistics

ROOT = Path(__file__).resolve().parent.parent
# measured on 8 networks of the lab's generator (23 L_f square, mean segment length 1)
LAB_RANGES = {"nodes_per_Lf2": (1.7, 3.4), "mean_connectivity": (3.32, 3.37),
              "length_std": (0.61, 0.78), "length_median": (0.81, 0.90),
              "length_p05": (0.20, 0.28), "length_min": (0.010, 0.041),
              "length_max": (5.4, 8.6), "fraction_below_0.2": (0.025, 0.049),
              "triangles_per_node": (0.038, 0.088), "interior_degree2_nodes": (14, 34),
              "attachment_nodes": (4, 20), "lab_units_per_Lf": (0.43, 0.54)}


def row(net) -> dict:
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--lab-size", type=float, default=25.0)
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(1001, 1009)))
    args = ap.parse_args()
    rows = []
    for seed in args.seeds:
        s = scene.load(ROOT / "scenes" / "paper.toml", ["network.generator='lab'",
                                                         f"network.lab_size={args.lab_size}",
                                                         f"network.seed={seed}"])
        t0 = time.perf_counter()
        try:
            net = scene_network(s)
        except NetworkError as err:
            print(f"seed {seed}: {err}")
            continue
        rows.append({"seed": seed, "seconds": time.perf_counter() - t0, **row(net)})
    keys = list(LAB_RANGES)
    print("| statistic | lab (8 seeds) | ours, lab generator: min - max | inside |")
    print("|---|---|---|---|")
    verdict = {}
    for k in keys:
        vals = [r[k] for r in rows]
        lo, hi = LAB_RANGES[k]
        inside = sum(lo <= v <= hi for v in vals)
        verdict[k] = inside
        print(f"| {k} | {lo:g}-{hi:g} | {min(vals):.3g}-{max(vals):.3g} | "
              f"{inside} of {len(vals)} |")
    print(f"generation: {min(r['seconds'] for r in rows):.1f}-"
          f"{max(r['seconds'] for r in rows):.1f} s per network (lab_size {args.lab_size:g})")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "lab_generator.json").write_text(json.dumps(
        {"lab_size": args.lab_size, "lab_ranges": LAB_RANGES, "rows": rows,
         "inside": verdict}, indent=1))


if __name__ == "__main__":
    main()
