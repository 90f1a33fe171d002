"""Static load continuation with adaptive steps, a stability monitor and a fallback stabilisation.

The load is one parameter lam; `set_load(lam)` updates the Dirichlet data and the dead loads
(external force = lam * f_ref). Each step: extrapolation predictor, dolfinx NewtonSolver
("incremental" criterion); grow the step after fast convergence, cut it after a failure. Where
plain Newton fails at the minimum step, a proximal (pseudo-dynamic) iteration
    F(w) + mu * (w - w_anchor) = 0,  anchor <- w, repeated until w stops moving,
is switched on, and its end state is polished by undamped Newton, so every accepted state
solves the undamped equations. Each accepted state is certified from one factorisation of its
tangent (stability.TangentFactor): undamped residual norm, Newton correction, number of
negative tangent eigenvalues (inertia) and the lowest eigenvalue, on any number of ranks.
When the inertia grows between two states a critical point is located (root of the lowest
eigenvalue) and the unstable state is left along the critical eigenvector (branch switching).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.nls.petsc
import numpy as np
import scipy.optimize
from petsc4py import PETSc

from fenics_fiber import compat
from fenics_fiber.solver.events import handle_events
from fenics_fiber.solver.problem import (AtRoundOff, EquilibriumProblem, PathTest,
                                         RoundOffFloor, StoppedSolve, largest_difference)
from fenics_fiber.solver.proximal import proximal
from fenics_fiber.solver.records import ContinuationError, State, Stats
from fenics_fiber.solver.stability import TangentFactor
from fenics_fiber.solver.steps import StepControl

MIN_INCREMENT = 1e-4      # L: floor of the predicted increment in the path-jump test
CRITICAL_OFFSET = 0.1     # a switch starts this fraction of the step past the critical load
RESTARTS = ("branch_switch", "event")   # states after which the predictor starts afresh


class Continuation:
    """Static continuation of one model: single solves (solve_at, relax, the proximal
    fallback), the certificate of a state (certify), critical points and branch switching,
    and the path (run). States are collected in `states`; counts in `stats`. `opts`: the
    scene's [solver] section (`Scene.solver`)."""

    def __init__(self, forms, bcs, set_load, f_ref, opts, comm, form_options=None,
                 on_accept=None, terms=(), event_hook=None):
        self.forms, self.bcs, self.set_load, self.opts, self.comm = forms, bcs, set_load, opts, comm
        self.on_accept = on_accept
        self.event_hook = event_hook      # fenics_fiber.solver.events.EventHook or None
        self.w = forms.w
        self.x = compat.petsc_vec(self.w)
        self.problem = EquilibriumProblem(forms, bcs, f_ref, terms,
                                   **compat.nonlinear_problem_kwargs(form_options))
        self.newton = dolfinx.nls.petsc.NewtonSolver(comm, self.problem)
        self.newton.convergence_criterion = "incremental"
        self.newton.rtol = opts.rtol
        self.newton.atol = opts.atol
        self.newton.max_it = opts.max_iterations
        self.newton.error_on_nonconvergence = False
        ksp = self.newton.krylov_solver
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType(opts.lu)
        if opts.lu == "petsc":
            ksp.getPC().setFactorOrdering("amd")
            ksp.getPC().setFactorShift(PETSc.Mat.FactorShiftType.NONE, 0.0)
        self.constrained = np.unique(np.concatenate(
            [bc.dof_indices()[0] for bc in bcs])) if bcs else np.zeros(0, dtype=np.int32)
        n_local = self.x.getLocalSize()
        self.tangent = TangentFactor(comm, self.constrained[self.constrained < n_local])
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
        self._pattern = [term.pattern() for term in self.problem.terms]

    def begin(self, x: np.ndarray, lam: float, last: State | None = None):
        """Start a new path (a branch) from state x at load lam; states are collected anew.
        `last`: the already certified state at x (a resumed path), so it is not certified
        again and the path goes on exactly as if it had never stopped."""
        self.x.array[:] = x
        self.lam = lam
        self.states = [] if last is None else [last]
        self.terms_changed()

    def restore(self, x: np.ndarray, lam: float | None = None):
        """Set the current iterate to x (a trial undone, a saved state taken up) and, if
        given, the load lam (applied to the model); the path's states are kept."""
        self.x.array[:] = x
        if lam is not None:
            self.set_load(lam)
            self.problem.lam = lam

    def record(self, state: State):
        """Add a state solved outside run() (the dynamic path's) to the path: it joins
        `states` and goes to on_accept like any accepted state."""
        self.states.append(state)
        if self.on_accept is not None:
            self.on_accept(state)

    def perturbation_return(self, size: float = 1e-4, seed: int = 0) -> float:
        """Max |w - w_0| after a random perturbation of size `size` (L_f, rad) and an
        undamped re-solve at the same load: ~0 when the state is an isolated stable
        equilibrium. The state is restored afterwards."""
        x0 = self.x.array.copy()
        rng = np.random.default_rng(seed)
        self.restore(x0 + size * rng.uniform(-1, 1, size=x0.shape))
        ok, _ = self.solve_at(self.lam)
        moved = float(np.abs(self.x.array - x0).max()) if ok else float("nan")
        self.restore(x0, self.lam)
        return moved

    def terms_changed(self):
        """After an energy term changed its sparsity (links formed, broken or restored): a
        fresh Jacobian matrix, so its pattern, and with it the factorisations' ordering and
        round-off, depend on the current model only and not on its history (a branch
        recomputed from its start state is then bitwise the same)."""
        key = [term.pattern() for term in self.problem.terms]
        if key != self._pattern:
            entries = [term.entries() for term in self.problem.terms]
            rows, cols = (np.concatenate([e[k] for e in entries] + [np.zeros(0, np.int64)])
                          for k in (0, 1))
            compat.replace_newton_matrix(self.newton, self.problem, rows, cols)
            self._pattern = key

    # -- single solves -------------------------------------------------------------------
    def solve_at(self, lam: float) -> tuple[bool, int]:
        """Newton at load lam from the current state; returns (converged, iterations)."""
        self.set_load(lam)
        self.problem.lam = lam
        t0 = time.perf_counter()
        r0, j0 = self.problem.timing["residual"], self.problem.timing["jacobian"]
        jacobians = self.problem.jacobians
        self.problem.in_newton = True
        self.problem.round_off = RoundOffFloor(self.opts.displacement_tol)
        try:
            n, ok = self.newton.solve(self.w)
        except AtRoundOff:              # converged to round-off
            n, ok = self.problem.jacobians - jacobians, True
            self.w.x.scatter_forward()
        except StoppedSolve:            # diverged or left the path: the iterations it took
            n, ok = self.problem.jacobians - jacobians, False
        except RuntimeError:
            n, ok = self.opts.max_iterations, False
        finally:
            self.problem.in_newton, self.problem.round_off = False, None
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
        if ok or self.opts.stabilisation != "proximal":
            return ok, n, "newton"
        self.x.array[:] = x0
        ok, m = proximal(self, lam)
        return ok, n + m, "proximal"

    def internal_force(self) -> PETSc.Vec:
        """dU/dw at the current state, no Dirichlet rows applied (reactions included)."""
        fint = dolfinx.fem.petsc.assemble_vector(self._fint_form)
        fint.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return fint

    # -- certificate ---------------------------------------------------------------------
    def _lowest_modes(self, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The tangent at the current state, factorised once (inertia in
        self.tangent.negative), and its k lowest eigenpairs (stability.TangentFactor)."""
        self.problem.J(self.x, self.newton.A)
        self.tangent.factor(self.newton.A)
        return self.tangent.lowest(k)

    def _energy_parts(self, lam: float) -> tuple[float, float, float]:
        """At the current w and load lam: the beam's stored energy, the energy terms' and
        the dead load's work (the potential is the first two less the third)."""
        energy = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._energy_form))
        work = lam * self.f_ref.dot(self.x) if self.f_ref is not None else 0.0
        stored = sum(term.energy(self.x, lam) for term in self.problem.terms)
        return energy, stored, work

    def potential(self, lam: float) -> float:
        """The total potential at the current w (its ghosts updated first) and load lam."""
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        energy, stored, work = self._energy_parts(lam)
        return energy + stored - work

    def certify(self, lam: float, iterations: int, step: float, how: str) -> State:
        """The certified State of the current w at load lam (docs/model.md section 6)."""
        t0 = time.perf_counter()
        p = self.problem
        b = self.newton.b
        p.F(self.x, b)
        residual = b.norm()
        fint = self.internal_force()
        scale = fint.norm()
        fint.destroy()
        energy, stored, work = self._energy_parts(lam)
        neg = min_eig = correction = None
        if self.opts.stability:
            self.problem.J(self.x, self.newton.A)
            neg = self.tangent.factor(self.newton.A)
            correction = self.tangent.correction(b)
            vals, _ = self.tangent.lowest(1)         # none where the factors are not finite
            min_eig = float(vals[0]) if vals.size else None
        # the residual alone certifies nothing when the tangent is nearly singular. The
        # certificate is the Newton correction |K^-1 r| (the estimated distance to the
        # equilibrium); residual/|lambda_min| is its worst case, reported beside it
        bound = residual / abs(min_eig) if min_eig else None
        if correction is not None:
            certified = correction <= self.opts.displacement_tol
        else:
            certified = residual <= self.opts.residual_tol * max(scale, 1e-300)
        self.stats.timing["certificate"] += time.perf_counter() - t0
        return State(load=lam, energy=float(energy), potential=float(energy + stored - work),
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
        bracket = {"pos": None, "neg": None}      # the last loads of each sign solved

        def lowest(lam):
            # start from the solved state nearest in load: brentq's iterates close in
            self.x.array[:] = min(solved, key=lambda s: abs(s[0] - lam))[1]
            if not self.solve_at(lam)[0]:
                raise ContinuationError("no equilibrium while locating a critical point", lam,
                                        lam_a)
            solved.append((lam, self.x.array.copy()))
            vals = self._lowest_modes()[0]
            if not vals.size:
                raise ContinuationError("the lowest eigenpair did not converge", lam, lam_a)
            value = vals[0]
            bracket["pos" if value > 0 else "neg"] = lam
            return value

        try:
            if lowest(lam_a) * lowest(lam_b) > 0:
                return {"load": None, "uncertainty": None}
            # a tolerance below brentq's own relative floor (4 eps |lam|) means that floor;
            # a subnormal critical_tolerance once made it 0, which brentq refuses
            tol = max(self.opts.critical_tolerance * abs(lam_b),
                      4 * np.finfo(float).eps * abs(lam_b), 1e-300)
            root = scipy.optimize.brentq(lowest, lam_a, lam_b, xtol=tol)
            return {"load": root, "uncertainty": tol}
        except ContinuationError:       # the bracket narrowed so far (the whole one if not)
            pos, neg = bracket["pos"], bracket["neg"]
            if pos is None or neg is None:
                pos, neg = lam_a, lam_b
            return {"load": 0.5 * (pos + neg), "uncertainty": 0.5 * abs(pos - neg)}
        finally:
            self.x.array[:] = saved
            self.set_load(lam_b)
            self.stats.timing["critical_search"] += time.perf_counter() - t0

    def _switch_branch(self, state: State) -> State | None:
        """Leave an unstable equilibrium along the lowest eigenvector; None if no stable one."""
        if not (self.serial and self.opts.branch_switching):
            return None
        vals, vecs = self._lowest_modes()
        if not vals.size:
            return None
        phi = vecs[:, 0]
        disp = np.abs(phi).max()
        phi *= self.opts.branch_perturbation / disp
        origin = self.x.array.copy()
        # plain Newton from two amplitudes first, the proximal iteration last
        damped = lambda lam: proximal(self, lam, curvature=vals[0])  # noqa: E731
        attempts = [(a, self.solve_at) for a in (1.0, 10.0)] + [(1.0, damped)]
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
        """Continue from the current state at lam_start (default: last load) to lam_end.

        Each step: predict and correct (_predict_correct); on failure cut the step or fall
        back on the proximal iteration (_on_failure); certify; retry a step that lost
        stability shorter (_retry_shorter), else locate the critical point and switch branch
        (_on_stability_change); let the event hook act (_events_at); accept (_accept)."""
        lam = self.lam if lam_start is None else lam_start
        if lam_end == lam:
            return self.states
        ctrl = StepControl.from_options(self.opts, lam, lam_end)
        path = _PathMemory()
        if not self.states:
            self._accept_initial(lam)
        while not ctrl.done(lam):
            target = ctrl.next_target(lam)
            x_conv = self.x.array.copy()
            ok, n, how = self._predict_correct(target, ctrl, path, x_conv)
            if not ok:
                self.x.array[:] = x_conv
                if ctrl.can_cut():
                    ctrl.cut_back()
                    self.stats.cutbacks += 1
                    continue
                n, how = self._on_failure(target, lam, x_conv)
            state = self.certify(target, n, ctrl.step, how)
            if self._retry_shorter(state, path, ctrl, x_conv):
                continue
            state = self._on_stability_change(state, lam, x_conv, n, how, ctrl, path)
            state = self._events_at(state, lam, x_conv, ctrl)
            if state is None:
                continue
            lam = self._accept(state, path, x_conv, ctrl)
            ctrl.accepted(how, n)
        return self.states

    def _accept_initial(self, lam: float):
        self.set_load(lam)
        self.problem.lam = lam
        self.states.append(self.certify(lam, 0, 0.0, "initial"))
        self.commit()
        if self.on_accept is not None:
            self.on_accept(self.states[-1])

    def _predict_correct(self, target, ctrl, path, x_conv) -> tuple[bool, int, str]:
        """Linear extrapolation from the last two states, then Newton. The path test: an
        iterate farther from the prediction than corrector_ratio x the predicted increment
        means Newton left the path (for another branch, or beyond a fold); the solve stops
        at that iterate and the step is cut. Every iterate is tested, the converged one
        included, so a solve that leaves the path costs the iterations it took to leave."""
        step = ctrl.step
        x_pred = x_conv if path.prev_x is None else \
            x_conv + (step / path.prev_step) * (x_conv - path.prev_x)
        self.x.array[:] = x_pred
        tested = path.prev_x is not None and ctrl.can_cut()
        if tested:
            increment = largest_difference(self.comm, x_pred, x_conv)
            bound = self.opts.corrector_ratio * max(increment, MIN_INCREMENT)
            self.problem.iterate_test = PathTest(x_pred, bound)
        try:
            ok, n = self.solve_at(target)
        finally:
            left = tested and self.problem.iterate_test.left
            self.problem.iterate_test = None
        if left:
            self.stats.events.append({"event": "path_jump_rejected", "load": target})
        return ok, n, "newton"

    def _on_failure(self, target, lam, x_conv) -> tuple[int, str]:
        """Plain Newton failed at the smallest step: the proximal iteration, or stop."""
        ok, n, how = False, 0, "newton"
        if self.opts.stabilisation == "proximal":
            ok, n = proximal(self, target)
            how = "proximal"
            # plain Newton found no equilibrium near the path even at the minimum step: if
            # the proximal one did, the path jumped (a snap)
            self.stats.events.append({
                "event": "snap" if ok else "proximal_failed", "load": target, "from_load": lam,
                "jump": float(np.abs(self.x.array - x_conv).max()) if ok else None})
        if not ok:
            self.x.array[:] = x_conv
            self.set_load(lam)
            raise ContinuationError(
                f"no converged equilibrium at load {target:.8g} (last converged {lam:.8g}) at "
                f"the minimum step {self.opts.min_step:g}"
                + (" even with the proximal stabilisation" if how == "proximal" else ""),
                target, lam)
        return n, how

    def _retry_shorter(self, state, path, ctrl, x_conv) -> bool:
        """A long step may have jumped onto another (unstable) branch: retry it shorter
        before calling it a critical point of the path. True: the step is to be redone."""
        path.lost_stability = (state.negative_eigenvalues or 0) > \
            (self.states[-1].negative_eigenvalues or 0)
        if path.lost_stability and path.retries < self.opts.stability_retries and \
                ctrl.can_cut():
            ctrl.retry_shorter(first=path.retries == 0)
            path.retries += 1
            self.stats.cutbacks += 1
            self.x.array[:] = x_conv
            return True
        path.retries = 0
        return False

    def _on_stability_change(self, state, lam, x_conv, n, how, ctrl, path) -> State:
        """Locate a critical point that was passed, and leave an unstable state."""
        if path.lost_stability:
            found = self._locate_critical(lam, x_conv, state.load)
            crit = found["load"]
            self.stats.critical_points.append(
                {"bracket": [lam, state.load], **found,
                 "negative_eigenvalues": [self.states[-1].negative_eigenvalues,
                                          state.negative_eigenvalues]})
            if crit is not None and self.opts.branch_switching:
                # leave the unstable path just past the critical point, where the new branch
                # is close; the rest of the step follows on the new branch
                near = crit + (state.load - crit) * CRITICAL_OFFSET
                self.x.array[:] = x_conv
                if self.solve_at(near)[0]:
                    # the next step goes on from here; a critical point right at the last
                    # state must not shrink it below the smallest step (it would never grow
                    # back with solver.grow = 1, and reach a zero step)
                    ctrl.set(max(abs(near - lam), ctrl.min_step * ctrl.total))
                    state = self.certify(near, n, abs(near - lam), how)
                else:
                    self.x.array[:] = x_conv
                    self.solve_at(state.load)
        if state.negative_eigenvalues:
            switched = self._switch_branch(state)
            self.stats.events.append({"event": "branch_switch" if switched else
                                      "unstable_state", "load": state.load})
            if switched is not None:
                state = switched
                ctrl.restore_after_switch()
        if not state.certified:
            self.stats.events.append({"event": "uncertified", "load": state.load,
                                      "residual": state.residual})
        return state

    def commit(self):
        """Internal variables of the model (plasticity) <- the current (accepted) state's."""
        if self.forms.plasticity is not None:
            self.forms.plasticity.commit()

    def _events_at(self, state, lam, x_conv, ctrl) -> State | None:
        """The event hook between converged steps (fenics_fiber.solver.events); None: the
        step is to be redone shorter (its events could not be located within it)."""
        if self.event_hook is None:
            return state
        t0 = time.perf_counter()
        continuous = state.how == "newton"     # not the end of a snap or a branch switch
        out = handle_events(self, self.event_hook, state, lam, x_conv, located=continuous)
        if out is None and ctrl.can_cut():
            self.x.array[:] = x_conv
            ctrl.cut_back()
            self.stats.cutbacks += 1
        elif out is None:
            out = handle_events(self, self.event_hook, state, lam, x_conv, located=False)
        self.stats.timing["events"] += time.perf_counter() - t0
        return out

    def _accept(self, state, path, x_conv, ctrl) -> float:
        """Record the state; no extrapolation across a jump to another branch or an event."""
        path.prev_x, path.prev_step = (None, None) if state.how in RESTARTS else \
            (x_conv, ctrl.step)
        self.states.append(state)
        self.stats.steps += 1
        self.lam = state.load
        self.commit()
        if self.on_accept is not None:
            self.on_accept(state)
        return state.load


@dataclass
class _PathMemory:
    """What one run() call remembers between steps: the predictor's last state and step, and
    the stability retries of the current step."""
    prev_x: np.ndarray | None = None
    prev_step: float | None = None
    retries: int = 0
    lost_stability: bool = False
