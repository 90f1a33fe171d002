"""What accuracy costs in time on single beams: tip error vs elements per beam vs wall time.

Cases: the cantilever at PL^2/EI = 10 (EI/EA L^2 = 1e-4) and the post-buckled column at
P/P_cr = 2.5, each against its exact Reissner elastica (shooting, rtol 1e-12), for 1..32 P2
elements with the 2-point Gauss rule, plus 8 elements with a 3-point rule (locking). Wall time
is the solve phase (JIT-compiled forms are cached before timing). Prints a table, writes JSON.
Usage: python benchmarks/beam_convergence.py [--out DIR]
"""
import argparse
import json
import logging
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "cantilever": (["load.alpha=10", "material.EI=1e-4"], "cantilever_tip", (10.0,)),
    "column": (["load.ratio=2.5"], "column_tip", (2.5,)),
}


def measure(case, elements, quadrature):
    from fenics_fiber import load_scene
    from fenics_fiber.experiment import single_beam
    from fenics_fiber.verification import elastica
    overrides, ref_name, ref_args = CASES[case]
    s = load_scene(ROOT / "scenes" / f"{case.split('_')[0]}.toml", overrides + [
        f"geometry.elements={elements}", f"model.quadrature_degree={quadrature}",
        "output.xdmf=false"])
    single_beam.run(s, Path("."))                        # warm the JIT cache
    t0 = time.perf_counter()
    r = single_beam.run(s, Path("."))
    wall = time.perf_counter() - t0
    exact = getattr(elastica, ref_name)(*ref_args)
    side = 1.0 if case == "cantilever" or r["tip"]["u_y"] > 0 else -1.0
    err = max(abs(r["tip"]["u_x"] - exact["u_x"]), abs(side * r["tip"]["u_y"] - exact["u_y"]),
              abs(side * r["tip"]["theta"] - exact["theta"]))
    return {"case": case, "elements": elements, "quadrature_degree": quadrature,
            "dofs": r["solver"]["dofs"], "steps": r["solver"]["steps"],
            "newton_iterations": r["solver"]["newton_iterations"], "wall_s": wall,
            "max_tip_error": err, "error": r["error"]}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/bench")
    args = p.parse_args()
    logging.getLogger().addFilter(lambda rec: rec.levelno >= logging.WARNING)
    import dolfinx.log
    dolfinx.log.set_log_level(dolfinx.log.LogLevel.ERROR)
    rows = []
    for case in CASES:
        for n in (1, 2, 4, 8, 16, 32):
            rows.append(measure(case, n, 2))
        rows.append(measure(case, 8, 4))
    print(f"{'case':<11}{'elem':>5}{'quad':>5}{'dofs':>6}{'steps':>6}{'newton':>7}"
          f"{'wall [s]':>10}{'max tip error':>15}")
    for r in rows:
        print(f"{r['case']:<11}{r['elements']:>5}{r['quadrature_degree']:>5}{r['dofs']:>6}"
              f"{r['steps']:>6}{r['newton_iterations']:>7}{r['wall_s']:>10.3f}"
              f"{r['max_tip_error']:>15.2e}" + ("  FAILED" if r["error"] else ""))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "beam_convergence.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'beam_convergence.json'}")


if __name__ == "__main__":
    main()
