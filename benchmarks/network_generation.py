"""Cost of building the paper's network: generation + inclusion cut, and gmsh + dolfinx meshing,
for domains of 23, 46 and 92 L_f at the default density. Each size runs in its own process so
the peak memory (max RSS) is that size's. Prints a table, writes JSON.
Usage: python benchmarks/network_generation.py [--out DIR] [--sizes 23 46 92]
"""
import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def one(size: float) -> dict:
    from fenics_fiber import load_scene, network
    from fenics_fiber.network.mesh import mesh_network
    s = load_scene(ROOT / "scenes" / "paper.toml", [f"network.domain_size={size}"])
    p = s.network
    t0 = time.perf_counter()
    net = network.cut_inclusion(network.generate(p), s.inclusion.diameter,
                                p.min_segment)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    meshes = mesh_network(net, p.elements_per_segment)
    t_mesh = time.perf_counter() - t0
    st = network.statistics(net)
    return {"domain_size": size, "n_nodes": st["n_nodes"], "n_segments": st["n_segments"],
            "n_attachment_nodes": st["n_attachment_nodes"],
            "mean_connectivity": st["mean_connectivity"],
            "cells": meshes.fibers.topology.index_map(1).size_global,
            "generate_s": t_gen, "mesh_s": t_mesh,
            "max_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--sizes", nargs="+", type=float, default=[23.0, 46.0, 92.0])
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one)))
        return
    rows = []
    for size in args.sizes:
        p = subprocess.run([sys.executable, __file__, "--one", str(size)], capture_output=True,
                           text=True, check=True)
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
    print(f"{'domain':>7}{'nodes':>8}{'segments':>10}{'attach':>8}{'<z>':>7}{'cells':>8}"
          f"{'generate [s]':>14}{'mesh [s]':>10}{'peak RSS [MiB]':>16}")
    for r in rows:
        print(f"{r['domain_size']:>7.0f}{r['n_nodes']:>8}{r['n_segments']:>10}"
              f"{r['n_attachment_nodes']:>8}{r['mean_connectivity']:>7.3f}{r['cells']:>8}"
              f"{r['generate_s']:>14.2f}{r['mesh_s']:>10.2f}{r['max_rss_MiB']:>16.0f}")
    for a, b in zip(rows, rows[1:]):
        f = b["n_segments"] / a["n_segments"]
        print(f"{a['domain_size']:.0f} -> {b['domain_size']:.0f} L_f: segments x{f:.2f}, "
              f"generation x{b['generate_s'] / a['generate_s']:.2f}, "
              f"meshing x{b['mesh_s'] / a['mesh_s']:.2f}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "network_generation.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'network_generation.json'}")


if __name__ == "__main__":
    main()
