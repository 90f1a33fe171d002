"""Can one network run faster on several MPI ranks here? The factorisation of its tangent
decides: every Newton iteration and every certificate factorises it, and the certificate needs
a direct factorisation (its inertia). For each domain size, rank 0 assembles the paper
scene's tangent at the reference (seed 1, Dirichlet rows included) and writes it as a PETSc
binary file; every rank loads it (rows split in contiguous blocks) and times, best of 5, the
numeric refactorisation (the symbolic one reused, as in Newton) and one solve, for each
direct solver Debian's PETSc has: PETSc's own Cholesky and LU (AMD; serial only, what a
serial run's certificate and Newton solves use) and MUMPS' (LDL^T and LU, what they use on
several ranks). SuperLU_dist, the
third, is left out: on 2 ranks it corrupted the heap (Debian 12's PETSc 3.18) when it
factorised a second matrix in one process, and where it ran it was 3x slower than MUMPS.
Prints a table, writes JSON (one file per rank count).

Usage: [mpirun -n 2] python benchmarks/parallel_factor.py [--sizes 46,92] [--out out/bench]
"""
import argparse
import json
import sys
import time
from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
REPEATS = 5
SOLVERS = [("petsc", "cholesky"), ("petsc", "lu"), ("mumps", "cholesky"), ("mumps", "lu")]


def write_tangent(size: float, path: Path):
    """Rank 0: the paper scene's tangent at the reference to `path`."""
    import dolfinx.fem.petsc

    from fenics_fiber import load_scene
    from fenics_fiber.model.network import NetworkModel
    s = load_scene(ROOT / "scenes/paper.toml",
                   ["output.xdmf=false", f"network.domain_size={size}"])
    model = NetworkModel(s, comm=MPI.COMM_SELF)
    A = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(model.forms.jacobian),
                                          bcs=model.bcs)
    A.assemble()
    viewer = PETSc.Viewer().createBinary(str(path), "w", comm=MPI.COMM_SELF)
    A.view(viewer)
    viewer.destroy()


def load(path: Path, comm) -> PETSc.Mat:
    A = PETSc.Mat().create(comm)
    A.setType("aij")
    viewer = PETSc.Viewer().createBinary(str(path), "r", comm=comm)
    A.load(viewer)
    viewer.destroy()
    A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    return A


def time_solver(A: PETSc.Mat, kind: str, solver: str, comm) -> dict:
    """Best-of-REPEATS numeric refactorisation and solve [ms] with `solver`."""
    ksp = PETSc.KSP().create(comm)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType(kind)
    pc.setFactorSolverType(solver)
    if solver == "petsc":
        pc.setFactorOrdering("amd")
    b = A.createVecLeft()
    b.set(1.0)
    x = b.duplicate()
    ksp.setOperators(A)
    ksp.setUp()
    ksp.solve(b, x)                     # the symbolic factorisation, kept from here on
    numeric, solve = [], []
    for _ in range(REPEATS):
        A.shift(0.0)                    # the same pattern with "new" values
        A.assemble()
        ksp.setOperators(A)
        comm.Barrier()
        t0 = time.perf_counter()
        ksp.setUp()
        comm.Barrier()
        t1 = time.perf_counter()
        ksp.solve(b, x)
        comm.Barrier()
        numeric.append(t1 - t0)
        solve.append(time.perf_counter() - t1)
    for obj in (ksp, b, x):
        obj.destroy()
    return {"numeric_ms": 1e3 * min(numeric), "solve_ms": 1e3 * min(solve)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="46,92")
    ap.add_argument("--out", default="out/bench")
    args = ap.parse_args()
    comm, out = MPI.COMM_WORLD, Path(args.out)
    solvers = [s for s in SOLVERS if comm.size == 1 or s[0] != "petsc"]   # PETSc's: serial
    rows = []
    for size in (float(s) for s in args.sizes.split(",")):
        path = out / f"tangent_{size:g}.bin"
        if comm.rank == 0:
            out.mkdir(parents=True, exist_ok=True)
            write_tangent(size, path)       # always fresh: no earlier file is trusted
        comm.Barrier()
        A = load(path, comm)
        for solver, kind in solvers:
            rows.append({"domain_size": size, "dofs": A.getSize()[0], "ranks": comm.size,
                         "solver": f"{solver} {kind}"} | time_solver(A, kind, solver, comm))
        A.destroy()
    if comm.rank == 0:
        print(f"{'L_f':>5}{'dofs':>9}{'ranks':>6}  {'solver':<22}{'numeric ms':>11}"
              f"{'solve ms':>10}")
        for r in rows:
            print(f"{r['domain_size']:>5g}{r['dofs']:>9}{r['ranks']:>6}  {r['solver']:<22}"
                  f"{r['numeric_ms']:>11.1f}{r['solve_ms']:>10.1f}")
        (out / f"parallel_factor_{comm.size}ranks.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
