"""Static load continuation with adaptive steps, a stability monitor and a fallback stabilisation.

The load is one parameter lam; `set_load(lam)` updates the Dirichlet data and the dead loads
(external force = lam * f_ref). Each step: extrapolation predictor, dolfinx NewtonSolver
("incremental" criterion); grow the step after fast convergence, cut it after a failure. Where
plain Newton fails at the minimum step, a proximal (pseudo-dynamic) iteration
    F(w) + mu * (w - w_anchor) = 0,  anchor <- w, repeated until w stops moving,
is switched on, and its end state is polished by undamped Newton, so every accepted state
solves the undamped equations. Each accepted state is certified: undamped residual norm,
number of negative tangent eigenvalues (MUMPS inertia) and, in serial, the lowest eigenvalue.
When the inertia grows between two states a critical point is located (root of the lowest
eigenvalue) and the unstable state is left along the critical eigenvector (branch switching).
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import scipy.optimize
from petsc4py import PETSc

from fenics_fiber import compat
from fenics_fiber.solver.stability import InertiaCounter, lowest_modes


class ContinuationError(RuntimeError):
    """The solver could not pass a load level; the last converged state is kept."""

    def __init__(self, message: str, load: float, last_load: float):
        super().__init__(message)
        self.load = load
        self.last_load = last_load


class BeamProblem(compat.nonlinear_problem_class()):
    """Residual F(w) - lam f_ref + mu D (w - anchor) for dolfinx's NewtonSolver.

    The last term is off (mu = 0) except in the proximal iteration (D = identity on free
    dofs) and in implicit dynamics (D = lumped mass on free dofs). `ports` = (dofs, S, target)
    adds the linear port energy 1/2 (w[dofs] - target(lam))^T S (w[dofs] - target(lam)) of a
    condensed elastic body (the compliant inclusion)."""

    def __init__(self, forms, bcs, f_ref: PETSc.Vec | None, ports=None, **kwargs):
        super().__init__(forms.residual, forms.w, bcs, forms.jacobian, **kwargs)
        self.forms = forms
        self.f_ref = f_ref
        self.ports = ports
        self.timing = {"residual": 0.0, "jacobian": 0.0}   # assembly wall seconds
        self.lam = 0.0
        self.mu = 0.0
        self.anchor = None
        self.free_mask = None
        self.metric = None      # D as a vector (free dofs only)
        self._diagonal = None   # work vector for mu D

    def F(self, x, b):
        t0 = time.perf_counter()
        super().F(x, b)
        if self.f_ref is not None and self.lam != 0.0:
            b.axpy(-self.lam, self.f_ref)
        if self.mu:
            d = x.copy()
            d.axpy(-1.0, self.anchor)
            d.pointwiseMult(d, self.metric)
            b.axpy(self.mu, d)
            d.destroy()
        if self.ports is not None:
            dofs, S, target = self.ports
            b.setValues(dofs, S @ (x.getValues(dofs) - target(self.lam)),
                        addv=PETSc.InsertMode.ADD_VALUES)
            b.assemble()
        self.timing["residual"] += time.perf_counter() - t0

    def J(self, x, A):
        t0 = time.perf_counter()
        super().J(x, A)
        if self.ports is not None:
            dofs, S, _ = self.ports
            A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            A.setValues(dofs, dofs, S, addv=PETSc.InsertMode.ADD_VALUES)
            A.assemble()
        if self.mu:
            # one work vector: a temporary Vec per Jacobian (metric * mu) leaked ~1 vector of
            # memory per Newton iteration in long dynamic runs
            if self._diagonal is None:
                self._diagonal = self.metric.duplicate()
            self._diagonal.array[:] = self.mu * self.metric.array
            A.setDiagonal(self._diagonal, addv=PETSc.InsertMode.ADD_VALUES)
            A.assemble()
        self.timing["jacobian"] += time.perf_counter() - t0


@dataclass
class State:
    """One accepted equilibrium with its certificate."""
    load: float
    energy: float                 # strain energy
    potential: float              # strain energy - lam f_ref . w
    residual: float               # undamped static residual norm (free dofs)
    residual_scale: float         # norm of the internal force vector (reactions included)
    displacement_error_bound: float | None   # residual / |lowest eigenvalue| (serial)
    newton_correction: float | None          # max |K^-1 r|: estimated distance to equilibrium
    negative_eigenvalues: int | None
    min_eigenvalue: float | None
    iterations: int
    step: float
    how: str = "newton"           # initial | newton | proximal | branch_switch
    certified: bool = False       # Newton correction <= displacement_tol (else rel. residual)
    stable: bool | None = None
    extra: dict = field(default_factory=dict)   # scene observables (tip, apex, ...)

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "extra"}
        d.update(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "State":
        """The State of a to_dict() record (fields by name, the rest as extra)."""
        names = set(cls.__dataclass_fields__) - {"extra"}
        return cls(**{k: d[k] for k in names if k in d},
                   extra={k: v for k, v in d.items() if k not in names})


@dataclass
class Stats:
    steps: int = 0
    newton_iterations: int = 0
    cutbacks: int = 0
    failed_solves: int = 0
    proximal_activations: int = 0
    proximal_iterations: int = 0
    branch_switches: int = 0
    critical_points: list = field(default_factory=list)
    events: list = field(default_factory=list)
    timing: dict = field(default_factory=lambda: {
        "newton": 0.0, "newton.residual": 0.0, "newton.jacobian": 0.0, "certificate": 0.0,
        "critical_search": 0.0})

    def summary(self, dofs: int) -> dict:
        """The results document's `solver` entry."""
        return dict(self.__dict__) | {"dofs": dofs}

    def snapshot(self) -> "Stats":
        return Stats(**copy.deepcopy(self.__dict__))

    def since(self, earlier: "Stats") -> "Stats":
        """What was counted after `earlier` (a snapshot of these stats)."""
        return Stats(**{k: _difference(v, getattr(earlier, k))
                        for k, v in self.__dict__.items()})

    def to_dict(self) -> dict:
        return copy.deepcopy(self.__dict__)

    @classmethod
    def total(cls, parts: list[dict]) -> "Stats":
        """The sum of Stats.to_dict() records (counts added, lists joined, timing added)."""
        out = cls()
        for part in parts:
            for k, v in part.items():
                setattr(out, k, _sum(getattr(out, k), v))
        return out


def _difference(now, before):
    if isinstance(now, dict):
        return {k: now[k] - before.get(k, 0.0) for k in now}
    if isinstance(now, list):
        return copy.deepcopy(now[len(before):])
    return now - before


def _sum(a, b):
    if isinstance(a, dict):
        return {k: a.get(k, 0.0) + b.get(k, 0.0) for k in a.keys() | b.keys()}
    if isinstance(a, list):
        return a + copy.deepcopy(b)
    return a + b


class Continuation:
    def __init__(self, forms, bcs, set_load, f_ref, opts: dict, comm, form_options=None,
                 on_accept=None, ports=None):
        self.forms, self.bcs, self.set_load, self.opts, self.comm = forms, bcs, set_load, opts, comm
        self.on_accept = on_accept
        self.w = forms.w
        self.x = compat.petsc_vec(self.w)
        self.problem = BeamProblem(forms, bcs, f_ref, ports,
                                   **compat.nonlinear_problem_kwargs(form_options))
        self.newton = compat.newton_solver(comm, self.problem)
        self.newton.convergence_criterion = "incremental"
        self.newton.rtol = opts["rtol"]
        self.newton.atol = opts["atol"]
        self.newton.max_it = opts["max_iterations"]
        self.newton.error_on_nonconvergence = False
        ksp = self.newton.krylov_solver
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType(opts["lu"])
        if opts["lu"] == "petsc":
            ksp.getPC().setFactorOrdering("amd")
            ksp.getPC().setFactorShift(PETSc.Mat.FactorShiftType.NONE, 0.0)
        self.inertia = InertiaCounter(comm) if opts["stability"] else None
        self.constrained = np.unique(np.concatenate(
            [bc.dof_indices()[0] for bc in bcs])) if bcs else np.zeros(0, dtype=np.int32)
        n_local = self.x.getLocalSize()
        mask = np.ones(n_local)
        mask[self.constrained[self.constrained < n_local]] = 0.0
        self.free = np.flatnonzero(mask).astype(np.int32)
        self.problem.free_mask = self.x.duplicate()
        self.problem.free_mask.setArray(mask)
        self.problem.metric = self.problem.free_mask
        self.f_ref = f_ref
        self._energy_form = compat.form(forms.strain_energy, form_options)
        self._fint_form = compat.form(forms.residual, form_options)
        self.stats = Stats()
        self.states: list[State] = []
        self.lam = 0.0
        self.serial = comm.size == 1

    def begin(self, x: np.ndarray, lam: float, last: State | None = None):
        """Start a new path (a branch) from state x at load lam; states are collected anew.
        `last`: the already certified state at x (a resumed path), so it is not certified
        again and the path goes on exactly as if it had never stopped."""
        self.x.array[:] = x
        self.lam = lam
        self.states = [] if last is None else [last]

    # -- single solves -------------------------------------------------------------------
    def solve_at(self, lam: float) -> tuple[bool, int]:
        self.set_load(lam)
        self.problem.lam = lam
        t0 = time.perf_counter()
        r0, j0 = self.problem.timing["residual"], self.problem.timing["jacobian"]
        try:
            n, ok = self.newton.solve(self.w)
        except RuntimeError:
            n, ok = self.opts["max_iterations"], False
        self.stats.timing["newton"] += time.perf_counter() - t0
        self.stats.timing["newton.residual"] += self.problem.timing["residual"] - r0
        self.stats.timing["newton.jacobian"] += self.problem.timing["jacobian"] - j0
        self.stats.newton_iterations += n
        ok = bool(ok) and np.all(np.isfinite(self.x.array))
        if not ok:
            self.stats.failed_solves += 1
        return ok, int(n)

    def relax(self, lam: float) -> tuple[bool, int, str]:
        """Static equilibrium at lam from the current w: plain Newton, then (if the scene's
        stabilisation allows) the proximal iteration from the same start. Returns
        (converged, iterations, how)."""
        x0 = self.x.array.copy()
        ok, n = self.solve_at(lam)
        if ok or self.opts["stabilisation"] != "proximal":
            return ok, n, "newton"
        self.x.array[:] = x0
        ok, m = self._proximal(lam)
        return ok, n + m, "proximal"

    def _proximal(self, lam: float, curvature: float | None = None) -> tuple[bool, int]:
        """Pseudo-dynamic fallback from the current w at load lam; ends with undamped Newton.

        mu starts at proximal_weight * mean|diag K| and halves (quarters after fast inner
        solves) down to 2 |lowest eigenvalue|, so an unstable mode grows by ~2x per step
        while each inner problem K + mu I stays positive definite. Near a fold the iteration
        creeps: successive moves shrink by a steady ratio q close to 1. Then the remaining
        distance, move q / (1 - q), decides when to stop, and an Aitken step (the move times
        q / (1 - q)) jumps ahead. If the final undamped Newton fails, the iteration resumes
        (three rounds at most), unless Newton stayed within displacement_tol of the proximal
        end state (a round-off failure of its increment criterion).
        """
        p = self.problem
        self.stats.proximal_activations += 1
        self.set_load(lam)
        p.lam = lam
        A = self.newton.A
        p.J(self.x, A)
        diag_mean = float(np.mean(np.abs(A.getDiagonal().array[self.free]))) if \
            self.free.size else 1.0
        if curvature is None and self.serial:
            curvature = lowest_modes(A, self.free, 1)[0][0]
        floor = max(2.0 * abs(curvature or 0.0), 1e-10 * diag_mean)
        mu = max(self.opts["proximal_weight"] * diag_mean, floor)
        p.anchor = self.x.copy()
        total = 0
        for _round in range(3):
            ok, n, mu = self._proximal_round(lam, mu, floor, diag_mean)
            total += n
            if not ok:
                break
            x_end = self.x.array.copy()
            ok, n = self.solve_at(lam)
            total += n
            if ok:
                break
            # near a fold Newton's own increment criterion can fail on round-off alone
            # (increments ~1e-11 against atol 1e-12): if Newton did not move the proximal
            # end state beyond the certificate's tolerance, keep that state; the certificate
            # (Newton correction |K^-1 r|) then decides whether it is an equilibrium
            if np.abs(self.x.array - x_end).max() < self.opts["displacement_tol"]:
                self.x.array[:] = x_end
                ok = True
                break
        self.stats.proximal_iterations += total
        return ok, total

    def _proximal_round(self, lam, mu, floor, diag_mean) -> tuple[bool, int, float]:
        """Proximal iterations until w stops moving; returns (ok, Newton iterations, mu)."""
        p = self.problem
        total, moves = 0, []
        tol = 1e-9 * max(np.linalg.norm(self.x.array), 1.0)
        try:
            for _ in range(500):
                p.anchor.array[:] = self.x.array
                p.mu = mu
                ok, n = self.solve_at(lam)
                total += n
                if not ok:
                    self.x.array[:] = p.anchor.array
                    mu *= 10.0
                    moves.clear()
                    if mu > 1e6 * diag_mean:
                        return False, total, mu
                    continue
                move = np.linalg.norm(self.x.array - p.anchor.array)
                moves.append(move)
                q = moves[-1] / moves[-2] if len(moves) > 1 and moves[-2] > 0 else 0.0
                remaining = move * q / (1.0 - q) if 0.0 < q < 1.0 else move
                if move < tol and remaining < 10 * tol:
                    break
                steady = len(moves) > 5 and mu == floor and 0.5 < q < 0.999 and all(
                    abs(moves[-k] / moves[-k - 1] - q) < 0.01 for k in range(2, 5))
                if steady:            # Aitken: jump ahead along the creeping direction
                    self.x.array[:] += (self.x.array - p.anchor.array) * (q / (1.0 - q))
                    moves.clear()
                mu = max(mu * (0.25 if n <= 3 else 0.5), floor)
        finally:
            p.mu = 0.0
        return True, total, mu

    def internal_force(self) -> PETSc.Vec:
        """dU/dw at the current state, no Dirichlet rows applied (reactions included)."""
        fint = dolfinx.fem.petsc.assemble_vector(self._fint_form)
        fint.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return fint

    # -- certificate ---------------------------------------------------------------------
    def certify(self, lam: float, iterations: int, step: float, how: str) -> State:
        t0 = time.perf_counter()
        p = self.problem
        b = self.newton.b
        p.F(self.x, b)
        residual = b.norm()
        fint = self.internal_force()
        scale = fint.norm()
        fint.destroy()
        energy = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._energy_form))
        work = lam * self.f_ref.dot(self.x) if self.f_ref is not None else 0.0
        neg = min_eig = correction = None
        if self.inertia is not None:
            p.J(self.x, self.newton.A)
            neg = self.inertia.negative_eigenvalues(self.newton.A)
            correction = self.inertia.correction(b)
            if self.serial:
                vals, _ = lowest_modes(self.newton.A, self.free, 1, negative=neg)
                min_eig = float(vals[0])
        # the residual alone certifies nothing when the tangent is nearly singular. The
        # certificate is the Newton correction |K^-1 r| (the estimated distance to the
        # equilibrium); residual/|lambda_min| is its worst case, reported beside it
        bound = residual / abs(min_eig) if min_eig else None
        if correction is not None:
            certified = correction <= self.opts["displacement_tol"]
        else:
            certified = residual <= self.opts["residual_tol"] * max(scale, 1e-300)
        self.stats.timing["certificate"] += time.perf_counter() - t0
        return State(load=lam, energy=float(energy), potential=float(energy - work),
                     residual=float(residual), residual_scale=float(scale),
                     displacement_error_bound=None if bound is None else float(bound),
                     newton_correction=None if correction is None else float(correction),
                     negative_eigenvalues=neg, min_eigenvalue=min_eig, iterations=iterations,
                     step=step, how=how, certified=certified,
                     stable=None if neg is None else (certified and neg == 0))

    # -- critical points and branch switching --------------------------------------------
    def _locate_critical(self, lam_a: float, x_a: np.ndarray, lam_b: float) -> dict:
        """Load where the lowest eigenvalue crosses zero between two states (serial).

        Returns {"load", "uncertainty"}: brentq's root, or, when Newton gives up right at the
        singular point, the midpoint of the tightest bracket reached.
        """
        if not self.serial:
            return {"load": None, "uncertainty": None}
        t0 = time.perf_counter()
        saved = self.x.array.copy()
        solved = [(lam_a, x_a), (lam_b, saved)]   # the caller's current state is at lam_b
        bracket = {"pos": lam_a, "neg": lam_b}

        def lowest(lam):
            # start from the solved state nearest in load: brentq's iterates close in
            self.x.array[:] = min(solved, key=lambda s: abs(s[0] - lam))[1]
            if not self.solve_at(lam)[0]:
                raise ContinuationError("no equilibrium while locating a critical point", lam,
                                        lam_a)
            solved.append((lam, self.x.array.copy()))
            self.problem.J(self.x, self.newton.A)
            value = lowest_modes(self.newton.A, self.free, 1)[0][0]
            bracket["pos" if value > 0 else "neg"] = lam
            return value

        try:
            if lowest(lam_a) * lowest(lam_b) > 0:
                return {"load": None, "uncertainty": None}
            tol = self.opts["critical_tolerance"] * max(abs(lam_b), 1e-300)
            root = scipy.optimize.brentq(lowest, lam_a, lam_b, xtol=tol)
            return {"load": root, "uncertainty": tol}
        except ContinuationError:
            return {"load": 0.5 * (bracket["pos"] + bracket["neg"]),
                    "uncertainty": 0.5 * abs(bracket["pos"] - bracket["neg"])}
        finally:
            self.x.array[:] = saved
            self.set_load(lam_b)
            self.stats.timing["critical_search"] += time.perf_counter() - t0

    def _switch_branch(self, state: State) -> State | None:
        """Leave an unstable equilibrium along the lowest eigenvector; None if no stable one."""
        if not (self.serial and self.opts["branch_switching"]):
            return None
        self.problem.J(self.x, self.newton.A)
        vals, vecs = lowest_modes(self.newton.A, self.free, 1)
        phi = vecs[:, 0]
        disp = np.abs(phi).max()
        phi *= self.opts["branch_perturbation"] / disp
        origin = self.x.array.copy()
        # plain Newton from two amplitudes first, the proximal iteration last
        proximal = lambda lam: self._proximal(lam, curvature=vals[0])  # noqa: E731
        attempts = [(a, self.solve_at) for a in (1.0, 10.0)] + [(1.0, proximal)]
        for amplitude, solve in attempts:
            for sign in (1.0, -1.0):
                self.x.array[:] = origin + sign * amplitude * phi
                ok, n = solve(state.load)
                if not ok:
                    continue
                new = self.certify(state.load, n, state.step, "branch_switch")
                if new.stable and new.potential < state.potential:
                    self.stats.branch_switches += 1
                    return new
        self.x.array[:] = origin
        return None

    # -- the path --------------------------------------------------------------------------
    def run(self, lam_end: float, lam_start: float | None = None) -> list[State]:
        """Continue from the current state at lam_start (default: last load) to lam_end."""
        o = self.opts
        lam = self.lam if lam_start is None else lam_start
        span = lam_end - lam
        if span == 0:
            return self.states
        sign = math.copysign(1.0, span)
        total = abs(span)
        step = min(1.0 / o["steps"], o["max_step"]) * total
        prev_x, prev_step = None, None
        retries, step_before_retries = 0, step
        if not self.states:
            self.set_load(lam)
            self.problem.lam = lam
            self.states.append(self.certify(lam, 0, 0.0, "initial"))
            if self.on_accept is not None:
                self.on_accept(self.states[-1])
        while sign * (lam_end - lam) > 1e-14 * total:
            step = min(step, abs(lam_end - lam), o["max_step"] * total)
            target = lam_end if abs(lam_end - lam) - step <= 1e-12 * total else lam + sign * step
            x_conv = self.x.array.copy()
            x_pred = x_conv if prev_x is None else x_conv + (step / prev_step) * (x_conv - prev_x)
            self.x.array[:] = x_pred
            ok, n = self.solve_at(target)
            how = "newton"
            if ok and prev_x is not None and step * o["cut"] >= o["min_step"] * total:
                # a corrector longer than the predicted increment means Newton left the path
                # (e.g. jumped to another branch): take a shorter step instead
                correction = np.abs(self.x.array - x_pred).max()
                increment = np.abs(x_pred - x_conv).max()
                if correction > o["corrector_ratio"] * max(increment, 1e-4):
                    self.stats.events.append({"event": "path_jump_rejected", "load": target})
                    ok = False
            if not ok:
                self.x.array[:] = x_conv
                if step * o["cut"] >= o["min_step"] * total:
                    step *= o["cut"]
                    self.stats.cutbacks += 1
                    continue
                if o["stabilisation"] == "proximal":
                    ok, n = self._proximal(target)
                    how = "proximal"
                    # plain Newton found no equilibrium near the path even at the minimum
                    # step: if the proximal one did, the path jumped (a snap)
                    self.stats.events.append({
                        "event": "snap" if ok else "proximal_failed", "load": target,
                        "from_load": lam, "jump": float(np.abs(self.x.array - x_conv).max())
                        if ok else None})
                if not ok:
                    self.x.array[:] = x_conv
                    self.set_load(lam)
                    raise ContinuationError(
                        f"no converged equilibrium at load {target:.8g} (last converged "
                        f"{lam:.8g}) at the minimum step {o['min_step']:g}"
                        + (" even with the proximal stabilisation" if how == "proximal" else ""),
                        target, lam)
            state = self.certify(target, n, step, how)
            last = self.states[-1]
            lost_stability = (state.negative_eigenvalues or 0) > (last.negative_eigenvalues or 0)
            if lost_stability and retries < o["stability_retries"] and \
                    step * o["cut"] >= o["min_step"] * total:
                # a long step may have jumped onto another (unstable) branch: retry shorter
                # before calling it a critical point of the path
                if retries == 0:
                    step_before_retries = step
                retries += 1
                self.stats.cutbacks += 1
                self.x.array[:] = x_conv
                step *= o["cut"]
                continue
            retries = 0
            if lost_stability:
                found = self._locate_critical(lam, x_conv, target)
                crit = found["load"]
                self.stats.critical_points.append(
                    {"bracket": [lam, target], **found,
                     "negative_eigenvalues": [last.negative_eigenvalues,
                                              state.negative_eigenvalues]})
                if crit is not None and o["branch_switching"]:
                    # leave the unstable path just past the critical point, where the new
                    # branch is close; the rest of the step follows on the new branch
                    near = crit + (target - crit) * 0.1
                    self.x.array[:] = x_conv
                    if self.solve_at(near)[0]:
                        step, target = abs(near - lam), near
                        state = self.certify(target, n, step, how)
                    else:
                        self.x.array[:] = x_conv
                        self.solve_at(target)
            if state.negative_eigenvalues:
                switched = self._switch_branch(state)
                self.stats.events.append({"event": "branch_switch" if switched else
                                          "unstable_state", "load": target})
                if switched is not None:
                    state = switched
                    step = max(step, step_before_retries)   # the retries were for the path
            if not state.certified:
                self.stats.events.append({"event": "uncertified", "load": target,
                                          "residual": state.residual})
            # no extrapolation across a jump to another branch
            prev_x, prev_step = (None, None) if state.how == "branch_switch" else (x_conv, step)
            self.states.append(state)
            self.stats.steps += 1
            lam = target
            self.lam = lam
            if self.on_accept is not None:
                self.on_accept(state)
            if how == "newton" and n <= o["fast_iterations"]:
                step *= o["grow"]
        return self.states
