"""The proximal (pseudo-dynamic) fallback of the continuation, where plain Newton fails:
    F(w) + mu * (w - w_anchor) = 0,  anchor <- w,
repeated until w stops moving, then polished by undamped Newton, so its end state solves the
undamped equations. It works on a Continuation's current state (its iterate, problem and
counts)."""
from __future__ import annotations

import numpy as np

PROXIMAL_ROUNDS = 3       # proximal + polish rounds before giving up
PROXIMAL_ITERATIONS = 500  # inner solves per round
PROXIMAL_MU_CAP = 1e6     # x mean|diag K|: mu beyond this means no progress is possible
PROXIMAL_MU_UP = 10.0     # mu grows by this after a failed inner solve
PROXIMAL_MU_DOWN_FAST = 0.25   # mu shrinks by this after an inner solve of <= 3 iterations
PROXIMAL_MU_DOWN = 0.5    # ... and by this otherwise
PROXIMAL_FLOOR = 1e-10    # x mean|diag K|: lower bound of mu besides 2 |lambda_min|
PROXIMAL_TOL = 1e-9       # x max(|w|, 1): the iteration has stopped moving
AITKEN_WINDOW = 5         # moves whose ratio must be steady (within 0.01) before a jump
PASSAGE_COSINE = 0.999    # successive moves this parallel: the flow is along one mode
PASSAGE_DOUBLINGS = 6     # a passage jump goes up to 2^6 moves ahead


def proximal(cont, lam: float, curvature: float | None = None) -> tuple[bool, int]:
    """Pseudo-dynamic fallback from the current w at load lam; ends with undamped Newton.

    mu starts at proximal_weight * mean|diag K| and halves (quarters after fast inner
    solves) down to 2 |lowest eigenvalue|, so an unstable mode grows by ~2x per step
    while each inner problem K + mu I stays positive definite. Near a fold the iteration
    creeps: successive moves shrink by a steady ratio q close to 1. Then the remaining
    distance, move q / (1 - q), decides when to stop, and an Aitken step (the move times
    q / (1 - q)) jumps ahead; where successive moves are parallel without a steady ratio
    (the passage past a fold), `_passage_jump` does. If the final undamped Newton fails,
    the iteration resumes (three rounds at most), unless Newton stayed within
    displacement_tol of the proximal end state (a round-off failure of its increment
    criterion).
    """
    p = cont.problem
    cont.stats.proximal_activations += 1
    cont.set_load(lam)
    p.lam = lam
    A = cont.newton.A
    if curvature is None:           # assembles the tangent into A as it goes
        vals = cont._lowest_modes()[0]
        curvature = vals[0] if vals.size else 0.0
    else:
        p.J(cont.x, A)
    diag_mean = _stiffness_scale(cont, A)
    floor = max(2.0 * abs(curvature or 0.0), PROXIMAL_FLOOR * diag_mean)
    mu = max(cont.opts.proximal_weight * diag_mean, floor)
    p.anchor = cont.x.copy()
    total = 0
    for _round in range(PROXIMAL_ROUNDS):
        ok, n, mu = _proximal_round(cont, lam, mu, floor, diag_mean)
        total += n
        if not ok:
            break
        x_end = cont.x.array.copy()
        ok, n = cont.solve_at(lam)
        total += n
        if ok:
            break
        # near a fold Newton's own increment criterion can fail on round-off alone
        # (increments ~1e-11 against atol 1e-12): if Newton did not move the proximal
        # end state beyond the certificate's tolerance, keep that state; the certificate
        # (Newton correction |K^-1 r|) then decides whether it is an equilibrium
        if np.abs(cont.x.array - x_end).max() < cont.opts.displacement_tol:
            cont.x.array[:] = x_end
            ok = True
            break
    cont.stats.proximal_iterations += total
    return ok, total

def _stiffness_scale(cont, A) -> float:
    """mean |K_ii| over the free dofs no penalty term touches: the scale of the proximal
    term (a stiff penalty on a few dofs, e.g. cross-links, would set it otherwise)."""
    dofs = cont.free
    penalised = [term.penalised_dofs() for term in cont.problem.terms]
    if any(len(d) for d in penalised):
        dofs = np.setdiff1d(dofs, np.concatenate(penalised))
    return float(np.mean(np.abs(A.getDiagonal().array[dofs]))) if dofs.size else 1.0

def _proximal_round(cont, lam, mu, floor, diag_mean) -> tuple[bool, int, float]:
    """Proximal iterations until w stops moving; returns (ok, Newton iterations, mu)."""
    p = cont.problem
    total, moves, last = 0, [], None
    tol = PROXIMAL_TOL * max(np.linalg.norm(cont.x.array), 1.0)
    try:
        for _ in range(PROXIMAL_ITERATIONS):
            p.anchor.array[:] = cont.x.array
            p.mu = mu
            ok, n = cont.solve_at(lam)
            total += n
            if not ok:
                cont.x.array[:] = p.anchor.array
                mu *= PROXIMAL_MU_UP
                moves.clear()
                last = None
                if mu > PROXIMAL_MU_CAP * diag_mean:
                    return False, total, mu
                continue
            move_vec = cont.x.array - p.anchor.array
            move = np.linalg.norm(move_vec)
            moves.append(move)
            q = moves[-1] / moves[-2] if len(moves) > 1 and moves[-2] > 0 else 0.0
            remaining = move * q / (1.0 - q) if 0.0 < q < 1.0 else move
            if move < tol and remaining < 10 * tol:
                break
            steady = len(moves) > AITKEN_WINDOW and mu == floor and 0.5 < q < 0.999 and all(
                abs(moves[-k] / moves[-k - 1] - q) < 0.01 for k in range(2, AITKEN_WINDOW))
            if steady:            # Aitken: jump ahead along the creeping direction
                cont.x.array[:] += move_vec * (q / (1.0 - q))
                moves.clear()
                move_vec = None
            elif mu == floor and last is not None and cont.forms.plasticity is None and \
                    move_vec @ last > PASSAGE_COSINE * np.linalg.norm(last) * move and \
                    _passage_jump(cont, lam, move_vec):
                moves.clear()
                move_vec = None
            last = move_vec
            mu = max(mu * (PROXIMAL_MU_DOWN_FAST if n <= 3 else PROXIMAL_MU_DOWN), floor)
    finally:
        p.mu = 0.0
    return True, total, mu


def _passage_jump(cont, lam: float, move: np.ndarray) -> bool:
    """Where successive moves are parallel at the lowest weight, the iteration crawls along
    one mode (the passage past a fold, where the potential is nearly flat): jump ahead along
    the last move by 2, 4, 8, ... moves, as far as the potential keeps decreasing. Returns
    whether it jumped. Not with plasticity: its step minimises the incremental potential
    (stored energy plus dissipation), which `Continuation.potential` does not hold."""
    base = cont.x.array.copy()
    best, best_potential = 0.0, cont.potential(lam)
    alpha = 1.0
    for _ in range(PASSAGE_DOUBLINGS):
        alpha *= 2.0
        cont.x.array[:] = base + alpha * move
        trial = cont.potential(lam)
        if not trial < best_potential:
            break
        best, best_potential = alpha, trial
    cont.x.array[:] = base + best * move
    return best > 0.0
