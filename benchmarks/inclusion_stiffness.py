"""Compliant thermal inclusion -> rigid limit: contracted state (one level) for stiffness ratios
1e2 .. 1e8 against the rigid-inclusion run on the same network, with the cost of each.
Prints a table, writes JSON. Usage: python benchmarks/inclusion_stiffness.py [--out DIR]
       [--size 23] [--level 0.3]
"""
import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from fenics_fiber.io.files import load_arrays

ROOT = Path(__file__).resolve().parent.parent


def contract(sets, out):
    from fenics_fiber import load_scene
    from fenics_fiber.experiment import network_program as network_run
    s = load_scene(ROOT / "scenes" / "paper.toml", sets)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    r = network_run.run(s, out, progress=lambda *a: None)
    wall = time.perf_counter() - t0
    last = [st for st in r["states"] if st["phase"] == "contraction"][-1]
    x = load_arrays(out / last["state_file"], last["state_sha256"], "state")["w"]
    return x, last, wall, r["solver"]["newton_iterations"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--size", type=float, default=23.0)
    ap.add_argument("--level", type=float, default=0.3)
    args = ap.parse_args()
    logging.getLogger().addFilter(lambda rec: rec.levelno >= logging.WARNING)
    import dolfinx.log
    dolfinx.log.set_log_level(dolfinx.log.LogLevel.ERROR)
    base = [f"network.domain_size={args.size}", f"load.levels=[{args.level}]",
            "load.recovery=false", "output.xdmf=false"]
    work = Path(args.out) / "inclusion_stiffness"
    x_r, s_r, wall_r, it_r = contract(base, work / "rigid")
    rows = [{"model": "rigid", "ratio": None, "wall_s": wall_r, "newton_iterations": it_r,
             "energy": s_r["energy"], "max_diff_u": 0.0, "energy_rel_diff": 0.0}]
    for ratio in (1e2, 1e4, 1e6, 1e8):
        x, s, wall, it = contract(base + ["inclusion.model=compliant",
                                          f"inclusion.stiffness_ratio={ratio}"],
                                  work / f"compliant_{ratio:g}")
        rows.append({"model": "compliant", "ratio": ratio, "wall_s": wall,
                     "newton_iterations": it, "energy": s["energy"],
                     "max_diff_u": float(np.abs(x - x_r).max()),
                     "energy_rel_diff": abs(s["energy"] - s_r["energy"]) / s_r["energy"]})
    print(f"{'model':<10}{'ratio':>8}{'wall [s]':>10}{'newton':>8}{'energy':>12}"
          f"{'max |w - w_rigid|':>19}{'energy rel. diff':>18}")
    for r in rows:
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.0e}"
        print(f"{r['model']:<10}{ratio:>8}{r['wall_s']:>10.2f}{r['newton_iterations']:>8}"
              f"{r['energy']:>12.4e}{r['max_diff_u']:>19.2e}{r['energy_rel_diff']:>18.2e}")
    (Path(args.out) / "inclusion_stiffness.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
