"""Network statistics of both generators next to the lab's own networks, on the 23 L_f square:
the ranges measured on 8 networks of the lab's code (Octave, its shipped parameters), the 4 of
them kept in data/lab-networks/ (cut by our rule), 8 seeds of `network.generator = "lab"` and
8 of this project's generator, with the generation time. Prints a table and writes
OUT/lab_generator.json. Usage: python benchmarks/lab_generator.py [--out DIR] [--lab-size S]
"""
import argparse
import json
import time
from pathlib import Path

from fenics_fiber import load_scene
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
    """The compared statistics of one cut network."""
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


def measure(scene_file: str, overrides: list, seeds: list) -> list:
    """Rows (with the seed and the generation time) of each seed's cut network."""
    rows = []
    for seed in seeds:
        s = load_scene(ROOT / "scenes" / scene_file, overrides + [f"network.seed={seed}"])
        t0 = time.perf_counter()
        try:
            net = scene_network(s)
        except NetworkError as err:
            print(f"{scene_file} seed {seed}: {err}")
            rows.append({"seed": seed, "error": str(err)})
            continue
        rows.append({"seed": seed, "seconds": time.perf_counter() - t0, **row(net)})
    return rows


def cell(rows: list, key: str) -> str:
    """min-max over the rows, and how many of them lie in the lab's range."""
    vals = [r[key] for r in rows if r.get(key) is not None]
    if not vals:
        return "-"
    lo, hi = LAB_RANGES[key]
    inside = sum(lo <= v <= hi for v in vals)
    return f"{min(vals):.3g}-{max(vals):.3g} ({inside}/{len(rows)})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--lab-size", type=float, default=25.0)
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(1001, 1009)))
    args = ap.parse_args()
    groups = {
        "lab's networks (data/)": measure("paper-lab.toml", [], [1001, 1002, 1004, 1005]),
        "lab generator": measure("paper.toml", ["network.generator='lab'",
                                                f"network.lab_size={args.lab_size}"],
                                 args.seeds),
        "annealing generator": measure("paper.toml", [], list(range(1, 9)))}
    print("| statistic | lab, 8 seeds (measured) | " + " | ".join(groups) + " |")
    print("|---" * (2 + len(groups)) + "|")
    for key, (lo, hi) in LAB_RANGES.items():
        print(f"| {key} | {lo:g}-{hi:g} | " + " | ".join(cell(rows, key)
                                                       for rows in groups.values()) + " |")
    print("(min-max over the networks, and how many of them lie inside the lab's range)")
    for name, rows in groups.items():
        t = [r["seconds"] for r in rows if "seconds" in r]
        print(f"{name}: {min(t):.1f}-{max(t):.1f} s per network (generation or load, and cut)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "lab_generator.json").write_text(json.dumps(
        {"lab_size": args.lab_size, "lab_ranges": LAB_RANGES, "groups": groups}, indent=1))


if __name__ == "__main__":
    main()
