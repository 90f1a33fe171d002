"""How the cost of one network's full program grows with its size: for each case (domain size in
L_f, node density), the paper's program (contraction through the levels, recovery from each) in
a subprocess — wall time, DOFs, peak memory, Newton iterations, certificate share — and, in this
process, the split of one Newton iteration and of one certificate at eps_r = 0.1 (residual and
Jacobian assembly, the Jacobian's C++ assembly against a trivial form of the same sparsity,
LU factorisation and solve; Cholesky, correction solve, eigen solve). Fits the growth exponent
of wall time with DOFs. Prints a table, writes JSON and a log-log plot.

Usage: python benchmarks/scale.py [--cases 23:2 46:2 23:8] [--levels all|0.3,0.6]
       [--out out/bench] [--plot docs/performance.png]
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fresh_output import fresh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def program(size: float, density: float, levels: str | None, out: Path) -> dict:
    """The full program in a subprocess (serial): its results.json's counts and timings."""
    sets = [f"network.domain_size={size}", f"network.density={density}", "output.xdmf=false"]
    if levels:
        sets.append(f"load.levels=[{levels}]")
    cmd = [sys.executable, "-m", "fenics_fiber.cli", "run", str(ROOT / "scenes/paper.toml"),
           *sum((["--set", s] for s in sets), []), "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"scale: the run {size}:{density} failed: {proc.stderr.read()[-500:]}")
    doc = json.loads((out / "results.json").read_text())
    s, t = doc["solver"], doc["solver"]["timing"]
    return {"wall_s": wall, "dofs": s["dofs"], "peak_rss_mib": usage.ru_maxrss / 1024,
            "states": len(doc["states"]), "newton_iterations": s["newton_iterations"],
            "proximal_iterations": s["proximal_iterations"], "newton_s": t["newton"],
            "certificate_s": t["certificate"], "certificate_share": t["certificate"] / wall,
            "snaps": sum(e["event"] == "snap" for e in s["events"])}


def _best(f, repeat=5) -> float:
    """Best wall time of f() over `repeat` calls, in ms."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def iteration_split(size: float, density: float) -> dict:
    """One Newton iteration's and one certificate's parts at eps_r = 0.1, in ms."""
    import dolfinx.fem.petsc
    import ufl
    from petsc4py import PETSc

    from fenics_fiber import compat
    from fenics_fiber import load_scene
    from fenics_fiber.experiment.network_program import NetworkProgram

    tmp = Path(tempfile.mkdtemp())
    (tmp / "run").mkdir()
    scene = load_scene(ROOT / "scenes/paper.toml", [f"network.domain_size={size}",
                                                     f"network.density={density}",
                                                     "output.xdmf=false"])
    prog = NetworkProgram(scene, tmp / "run", progress=lambda *a: None)
    c, p = prog.cont, prog.cont.problem
    for lam in np.linspace(0.005, 0.1, 20):      # small steps: every solve converges
        if not c.solve_at(lam)[0]:
            raise SystemExit(f"scale: no equilibrium at eps_r = {lam:.3f} ({size}:{density})")
    A, b = c.newton.A, c.newton.b
    V = prog.model.forms.V
    trivial = compat.form(ufl.inner(ufl.TrialFunction(V), ufl.TestFunction(V))
                          * prog.model.forms.dx)
    jac = compat.form(prog.model.forms.jacobian)

    def assemble(form):
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, form, bcs=c.bcs)
        A.assemble()

    out = {"residual_ms": _best(lambda: p.F(c.x, b)), "jacobian_ms": _best(lambda: p.J(c.x, A)),
           "jacobian_cpp_ms": _best(lambda: assemble(jac)),
           "same_sparsity_trivial_form_ms": _best(lambda: assemble(trivial))}
    p.J(c.x, A)
    ksp = c.newton.krylov_solver
    ksp.setOperators(A)

    def factor():
        A.setValue(0, 0, 0.0, addv=PETSc.InsertMode.ADD_VALUES)   # a new matrix state
        A.assemble()
        ksp.setOperators(A)          # numeric factorisation again (symbolic kept)
        ksp.setUp()
    out["lu_factorisation_ms"] = _best(factor)
    d = b.duplicate()
    out["lu_solve_ms"] = _best(lambda: ksp.solve(b, d))

    def certificate_parts():
        p.J(c.x, A)
        t0 = time.perf_counter()
        c.tangent.factor(A)
        t1 = time.perf_counter()
        c.tangent.correction(b)
        t2 = time.perf_counter()
        c.tangent.lowest(1)
        return np.array([t1 - t0, t2 - t1, time.perf_counter() - t2])
    parts = 1e3 * np.min([certificate_parts() for _ in range(5)], axis=0)
    out.update({"cholesky_ms": parts[0], "correction_ms": parts[1], "eigen_ms": parts[2]})
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def growth_exponent(rows: list[dict]) -> float | None:
    """Least-squares slope of log(wall) against log(DOFs) over the density-2 cases."""
    pts = [(r["dofs"], r["wall_s"]) for r in rows if r["density"] == 2.0]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def plot(rows: list[dict], path: Path, exponent):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for density, marker in ((2.0, "o"), (8.0, "s")):
        sel = [r for r in rows if r["density"] == density]
        if sel:
            ax.loglog([r["dofs"] for r in sel], [r["wall_s"] for r in sel], marker,
                      label=f"wall, density {density:g}")
            ax.loglog([r["dofs"] for r in sel], [r["certificate_s"] for r in sel], marker,
                      mfc="none", label=f"certificate, density {density:g}")
    ax.set_xlabel("DOFs")
    ax.set_ylabel("seconds (serial, full program)")
    if exponent is not None:
        ax.set_title(f"wall ~ DOFs^{exponent:.2f} (density 2)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=["23:2", "46:2", "23:8"])
    ap.add_argument("--levels", default="all", help="'all' (the scene's 13) or e.g. 0.3,0.6")
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    base = Path(args.out) / "scale"
    rows = []
    for case in args.cases:
        size, density = (float(x) for x in case.split(":"))
        run_dir = base / f"{size:g}_{density:g}"
        row = {"size_Lf": size, "density": density,
               **program(size, density, None if args.levels == "all" else args.levels,
                         fresh(run_dir)),
               **iteration_split(size, density)}
        rows.append(row)
        print(f"{size:>5g} L_f  density {density:g}: {row['dofs']} dofs, {row['wall_s']:.1f} s, "
              f"certificate {100 * row['certificate_share']:.0f}%", flush=True)
    exponent = growth_exponent(rows)
    print(f"\n{'L_f':>5}{'dens':>5}{'dofs':>8}{'wall s':>8}{'MiB':>6}{'Newton':>7}{'cert%':>6}"
          f"{'F ms':>7}{'J ms':>7}{'Jc++':>7}{'Jtriv':>7}{'LU ms':>7}{'sol ms':>7}"
          f"{'chol':>7}{'eig ms':>7}")
    for r in rows:
        print(f"{r['size_Lf']:>5g}{r['density']:>5g}{r['dofs']:>8}{r['wall_s']:>8.1f}"
              f"{r['peak_rss_mib']:>6.0f}{r['newton_iterations']:>7}"
              f"{100 * r['certificate_share']:>6.0f}{r['residual_ms']:>7.2f}"
              f"{r['jacobian_ms']:>7.2f}{r['jacobian_cpp_ms']:>7.2f}"
              f"{r['same_sparsity_trivial_form_ms']:>7.2f}{r['lu_factorisation_ms']:>7.2f}"
              f"{r['lu_solve_ms']:>7.2f}{r['cholesky_ms']:>7.2f}{r['eigen_ms']:>7.2f}")
    print(f"growth of wall time with DOFs (density 2): exponent {exponent}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "scale.json").write_text(json.dumps(
        {"levels": args.levels, "rows": rows, "growth_exponent": exponent}, indent=1))
    if args.plot:
        plot(rows, Path(args.plot), exponent)


if __name__ == "__main__":
    main()
