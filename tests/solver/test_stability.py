"""TangentFactor against exact answers: the spectrum of a shifted 1D Laplacian chain (free dofs)
with Dirichlet rows in between; one factorisation per certificate; the same answers on 2 ranks."""
import json
import signal
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg
from conftest import ENV_BEFORE_MPI, ROOT, mpirun
from mpi4py import MPI
from petsc4py import PETSc

from fenics_fiber import exits
from fenics_fiber.exits import Terminated
from fenics_fiber.solver.stability import TangentFactor, _FactorSolve, to_scipy

N_FREE, EVERY = 600, 97            # above the size where a dense solve would be chosen


def chain(shift: float, comm=MPI.COMM_SELF):
    """K = tridiag(-1, 2, -1) - shift I on the free dofs, with a Dirichlet row (identity)
    after every EVERY free dofs; returns (K, local constrained rows, free global indices)."""
    total = N_FREE + N_FREE // EVERY
    constrained = np.array([i for i in range(total) if i % (EVERY + 1) == EVERY])
    free = np.setdiff1d(np.arange(total), constrained)
    A = PETSc.Mat().createAIJ([total, total], nnz=3, comm=comm)
    lo, hi = A.getOwnershipRange()
    for row in range(lo, hi):
        if row in constrained:
            A.setValue(row, row, 1.0)
            continue
        k = int(np.searchsorted(free, row))
        A.setValue(row, row, 2.0 - shift)
        for j in (k - 1, k + 1):
            if 0 <= j < N_FREE:
                A.setValue(row, free[j], -1.0)
    A.assemble()
    local = constrained[(constrained >= lo) & (constrained < hi)] - lo
    return A, local.astype(np.int32), free


def exact_eigenvalues(shift):
    j = np.arange(1, N_FREE + 1)
    return np.sort(2.0 - 2.0 * np.cos(j * np.pi / (N_FREE + 1)) - shift)


@pytest.mark.parametrize("negative", [0, 1, 3])
def test_inertia_and_lowest_eigenpair_of_the_chain(negative):
    lam = exact_eigenvalues(0.0)
    shift = 0.5 * (lam[negative - 1] + lam[negative]) if negative else -1e-3
    A, constrained, free = chain(shift)
    tf = TangentFactor(MPI.COMM_SELF, constrained)
    assert tf.factor(A) == negative
    vals, vecs = tf.lowest(1)
    exact = exact_eigenvalues(shift)
    # the algebraically lowest, also when eigenvalues are negative (not the lowest above 0)
    assert vals[0] == pytest.approx(exact[0], rel=1e-9)
    mode = np.sin(np.arange(1, N_FREE + 1) * np.pi / (N_FREE + 1))
    mode /= np.linalg.norm(mode)
    assert np.abs(vecs[free, 0] - mode).max() < 1e-6       # sign: largest entry positive
    assert np.all(np.delete(vecs[:, 0], free) == 0.0)


def test_the_correction_is_the_solve_with_the_same_factorisation():
    A, constrained, free = chain(0.5 * sum(exact_eigenvalues(0.0)[:2]))
    K = to_scipy(A).tocsc()
    tf = TangentFactor(MPI.COMM_SELF, constrained)
    PETSc.Log.begin()
    factorisations = PETSc.Log.Event("MatCholFctrNum").getPerfInfo()["count"]
    tf.factor(A)
    r = A.createVecLeft()
    r.array[:] = np.cos(np.arange(r.getSize()))
    r.array[np.delete(np.arange(r.getSize()), free)] = 0.0
    d = scipy.sparse.linalg.spsolve(K, r.array)
    assert tf.correction(r) == pytest.approx(np.abs(d).max(), rel=1e-9)
    tf.lowest(1)
    # inertia, correction and eigenpair: one numeric factorisation, none by the eigen solver
    assert PETSc.Log.Event("MatCholFctrNum").getPerfInfo()["count"] - factorisations == 1
    assert tf.correction(r) == pytest.approx(np.abs(d).max(), rel=1e-9)   # still usable
    # the next state (same sparsity): a numeric factorisation only, the symbolic one is kept
    symbolic = PETSc.Log.Event("MatCholFctrSym").getPerfInfo()["count"]
    A.shift(1e-3)
    tf.factor(A)
    tf.lowest(1)
    assert PETSc.Log.Event("MatCholFctrSym").getPerfInfo()["count"] == symbolic
    assert PETSc.Log.Event("MatCholFctrNum").getPerfInfo()["count"] - factorisations == 2


MPI_SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
from mpi4py import MPI
from solver.test_stability import chain, exact_eigenvalues
from fenics_fiber.solver.stability import TangentFactor
out = []
for negative in (0, 2):
    lam = exact_eigenvalues(0.0)
    shift = 0.5 * (lam[negative - 1] + lam[negative]) if negative else -1e-3
    A, constrained, free = chain(shift, MPI.COMM_WORLD)
    tf = TangentFactor(MPI.COMM_WORLD, constrained)
    neg = tf.factor(A)
    vals, vecs = tf.lowest(1)
    lo, hi = A.getOwnershipRange()
    full = MPI.COMM_WORLD.allgather((lo, vecs[:, 0].tolist()))
    v = [x for _, part in sorted(full) for x in part]
    exact = float(exact_eigenvalues(shift)[0])
    out.append({{"negative": neg, "lowest": float(vals[0]), "exact": exact,
                "peak": max(v, key=abs)}})
if MPI.COMM_WORLD.rank == 0:
    print(json.dumps(out))
"""


@pytest.mark.mpi
def test_the_same_certificate_on_two_ranks(tmp_path):
    script = tmp_path / "two_ranks.py"
    script.write_text(MPI_SCRIPT.format(tests=str(ROOT / "tests")))
    p = subprocess.run(mpirun(2) + [sys.executable, str(script)], capture_output=True, text=True,
                       cwd=ROOT, env=dict(ENV_BEFORE_MPI))
    assert p.returncode == 0, p.stderr[-2000:]
    for case, negative in zip(json.loads(p.stdout.strip().splitlines()[-1]), (0, 2)):
        assert case["negative"] == negative
        assert case["lowest"] == pytest.approx(case["exact"], rel=1e-9)
        assert case["peak"] > 0


@pytest.mark.parametrize("signum, interrupt", [(signal.SIGINT, KeyboardInterrupt),
                                               (signal.SIGTERM, Terminated)])
def test_a_signal_during_the_eigen_solve_is_delivered_after_it(monkeypatch, signum, interrupt):
    """Ctrl-C or SIGTERM arriving while SLEPc runs our preconditioner callback is the
    caller's interrupt once the solve is over: never a solve failure that leaves the state
    uncertified, nor SLEPc's error from destroying a half-solved EPS."""
    A, constrained, _ = chain(-1e-3)
    tf = TangentFactor(MPI.COMM_SELF, constrained)
    tf.factor(A)
    calls = []
    solve = _FactorSolve.apply

    def signalled(self, pc, x, y):
        calls.append(1)
        if len(calls) == 3:
            signal.raise_signal(signum)
        solve(self, pc, x, y)

    monkeypatch.setattr(_FactorSolve, "apply", signalled)
    # the command line's handlers (a background job may have been started with SIGINT ignored)
    previous = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
                signal.SIGTERM: signal.signal(signal.SIGTERM, exits._terminate)}
    try:
        with pytest.raises(interrupt):
            tf.lowest(1)
        assert len(calls) > 3                       # raised after the solve, not inside it
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler    # restored
        assert signal.getsignal(signal.SIGTERM) is exits._terminate
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    monkeypatch.setattr(_FactorSolve, "apply", solve)
    vals, _ = tf.lowest(1)                          # the factorisation is still usable
    assert vals[0] == pytest.approx(exact_eigenvalues(-1e-3)[0], rel=1e-9)
