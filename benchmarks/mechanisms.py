"""What a mechanism adds to a network run: the paper scene (one network, two levels, static)
elastic, with plasticity at a yield strain out of reach, at the literature's 2% and below it,
and with cross-link formation (out of reach, and at the default capture distance, with and
without rupture). Per case: wall, steps, Newton iterations, ms per step and per iteration,
wall in the event hook per step, yielded length, links formed and broken. Prints a table,
writes JSON. Usage: python benchmarks/mechanisms.py [--out out/bench]
       [--seed 1] [--levels 0.3,0.6]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from fresh_output import fresh

ROOT = Path(__file__).resolve().parent.parent
PLASTIC = "mechanisms.plasticity."
FORMATION = "mechanisms.formation."
CASES = {
    "elastic": [],
    "plasticity, eps_y 10 (out of reach)": [PLASTIC + "enabled=true", PLASTIC + "yield_strain=10"],
    "plasticity, eps_y 0.02": [PLASTIC + "enabled=true", PLASTIC + "yield_strain=0.02"],
    "plasticity, eps_y 0.005": [PLASTIC + "enabled=true", PLASTIC + "yield_strain=0.005"],
    "formation, max_angle 1e-9 (out of reach)": [FORMATION + "enabled=true",
                                                 FORMATION + "max_angle=1e-9"],
    "formation, capture 0.01": [FORMATION + "enabled=true"],
    "formation + rupture at 5 Euler loads": [FORMATION + "enabled=true",
                                             "mechanisms.rupture.enabled=true"],
}


def case(out: Path, sets: list[str]) -> dict:
    """Run one case into `out` (emptied first) and read its results."""
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(ROOT / "scenes/paper.toml"),
           *sum((["--set", s] for s in ["output.xdmf=false", *sets]), []), "--out", str(fresh(out))]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    doc = json.loads((out / "results.json").read_text())
    s = doc["solver"]
    return {"wall_s": wall, "steps": s["steps"], "newton_iterations": s["newton_iterations"],
            "ms_per_step": 1e3 * wall / max(s["steps"], 1),
            "ms_per_iteration": 1e3 * s["timing"]["newton"] / max(s["newton_iterations"], 1),
            "events_ms_per_step": 1e3 * s["timing"]["events"] / max(s["steps"], 1),
            "yielded_length": max(st.get("yielded_length", 0.0) for st in doc["states"]),
            "links_formed": max(st.get("links_formed", 0) for st in doc["states"]),
            "links_broken": max(st.get("links_broken", 0) for st in doc["states"]),
            "all_certified": all(st["certified"] for st in doc["states"])}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--levels", default="0.3,0.6")
    args = ap.parse_args()
    base = Path(args.out) / "mechanisms"
    common = [f"network.seed={args.seed}", f"load.levels=[{args.levels}]"]
    rows = {}
    for i, (name, sets) in enumerate(CASES.items()):
        rows[name] = case(base / f"case{i}", common + sets)
    print(f"{'case':<44}{'wall s':>8}{'steps':>7}{'Newton':>8}{'ms/step':>9}{'ms/it':>7}"
          f"{'hook ms/step':>13}{'yielded L_f':>12}{'links +/-':>11}{'certified':>10}")
    for name, r in rows.items():
        print(f"{name:<44}{r['wall_s']:>8.1f}{r['steps']:>7}{r['newton_iterations']:>8}"
              f"{r['ms_per_step']:>9.1f}{r['ms_per_iteration']:>7.2f}"
              f"{r['events_ms_per_step']:>13.1f}{r['yielded_length']:>12.3g}"
              f"{r['links_formed']:>7}/{r['links_broken']:<3}{str(r['all_certified']):>10}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "mechanisms.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
