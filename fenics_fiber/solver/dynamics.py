"""Implicit-dynamic quasi-static path (the paper's Abaqus *DYNAMIC, APPLICATION=QUASI-STATIC
analogue): backward Euler in time, lumped mass, mass-proportional damping, smooth-step ramp of
the load and a hold, then a certificate and a tight static re-solve of the end state.

With lumped mass M (rho A per length for u, rho I for theta), damping C = alpha M and
backward Euler, one time step is
    (1/dt^2 + alpha/dt) M (w - anchor) + F_int(w) = 0,  anchor = w_n + v_n / (1/dt + alpha),
i.e. the continuation's proximal term with D = M; v_{n+1} = (w - w_n)/dt. Backward Euler adds
numerical damping of its own. Units: time in s with EA = 1 force unit and L_f = 1.
"""
from __future__ import annotations

import time

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl

from fenics_fiber import compat
from fenics_fiber.solver.events import MAX_EVENTS_PER_LOAD


def lumped_mass(forms, rho_A: float, rho_I: float) -> np.ndarray:
    """Row sums of the consistent mass: integral of each shape function times rho A or rho I."""
    v = ufl.TestFunction(forms.V)
    form = compat.form((rho_A * (v[0] + v[1]) + rho_I * v[2]) * ufl.dx(domain=forms.V.mesh))
    vec = dolfinx.fem.petsc.assemble_vector(form)
    m = vec.array.copy()
    vec.destroy()
    return m


def smoothstep(s: float) -> float:
    """Abaqus SMOOTH STEP: 0 -> 1 with zero slope and curvature at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def rigid_split(diff_u: np.ndarray, diff_theta: np.ndarray, x: np.ndarray, c) -> dict:
    """Least-squares rigid motion (translation t, small rotation phi about c) of a difference
    field: du ~ t + phi ez x (x - c), dtheta ~ phi. Returns its share of the squared norm."""
    r = x - np.asarray(c)
    n = len(r)
    A = np.zeros((2 * n + len(diff_theta), 3))
    A[0:2 * n:2, 0] = 1.0
    A[1:2 * n:2, 1] = 1.0
    A[0:2 * n:2, 2] = -r[:, 1]
    A[1:2 * n:2, 2] = r[:, 0]
    A[2 * n:, 2] = 1.0
    b = np.concatenate([diff_u.ravel(), diff_theta])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    rigid = A @ coef
    total = float(b @ b)
    return {"translation": coef[:2].tolist(), "rotation": float(coef[2]),
            "rigid_fraction": float(rigid @ rigid / total) if total > 0 else 0.0,
            "difference_norm": float(np.sqrt(total))}


class DynamicPath:
    """Drives a Continuation's problem through time; records states through on_state."""

    def __init__(self, cont, opts):
        self.cont, self.o = cont, opts
        p = cont.problem
        mass = lumped_mass(cont.forms, opts.density, opts.density * opts.rotary_inertia)
        self.mass = mass
        self.metric = cont.x.duplicate()
        self.metric.setArray(mass * p.free_mask.array)
        self.stats = {"time_steps": 0, "dt_cuts": 0, "newton_iterations": 0, "wall_s": 0.0}

    def kinetic_energy(self, v: np.ndarray) -> float:
        """1/2 v^T M v of the last time step's velocity."""
        return 0.5 * float(v @ (self.mass * v))

    def _set_step(self, step: tuple, dt: float) -> float:
        """Set the backward-Euler step of length dt from step = (x_n, v_n, t_n, start, end):
        its anchor and inertia coefficient; returns its load."""
        x_n, v, t, start, end = step
        o, p = self.o, self.cont.problem
        p.anchor.array[:] = x_n + v / (1.0 / dt + o.damping)
        p.mu = 1.0 / dt**2 + o.damping / dt
        return start + (end - start) * smoothstep((t + dt) / o.ramp_time)

    def _locate(self, step: tuple, dt: float) -> tuple[float, float]:
        """The step length, within event_tolerance x dt, at whose end an event criterion is
        first exceeded (the step of length dt exceeds it, its start does not): bisection
        on the step length, each trial solved from the step's start. Leaves cont at that
        step's converged state; returns (its length, its load)."""
        cont, x_n = self.cont, step[0]
        lo, hi, x_hi = 0.0, dt, cont.x.array.copy()
        while hi - lo > cont.event_hook.tolerance * dt:
            mid = 0.5 * (lo + hi)
            cont.x.array[:] = x_n
            ok, n = cont.solve_at(self._set_step(step, mid))
            self.stats["newton_iterations"] += n
            if not ok:                   # keep the shortest exceeded step found
                break
            if cont.event_hook.excess(cont) <= 0:
                lo = mid
            else:
                hi, x_hi = mid, cont.x.array.copy()
        cont.x.array[:] = x_hi
        load = self._set_step(step, hi)  # that step's own anchor: converged already
        self.stats["newton_iterations"] += cont.solve_at(load)[1]
        return hi, load

    def _events(self, load: float, t: float) -> int:
        """The event hook after a located time step (fenics_fiber.solver.events): while a
        criterion is exceeded, apply the most overloaded event and solve the same time step
        again (same anchor and inertia). Records carry the `time`; `located` is true: the
        step was shortened to the event. Returns the Newton iterations of the re-solves."""
        cont, hook, its = self.cont, self.cont.event_hook, 0
        for _ in range(MAX_EVENTS_PER_LOAD):
            if hook.excess(cont) <= 0:
                return its
            record = hook.apply(cont)
            cont.terms_changed()
            cont.stats.events.append({"event": record.get("kind", "event"), "load": load,
                                      "located": True, "time": t,
                                      **{k: v for k, v in record.items() if k != "kind"}})
            ok, n = cont.solve_at(load)
            its += n
            if not ok:
                raise RuntimeError(f"implicit dynamics: no convergence after an event at "
                                   f"t = {t:.6g} s (eps_r {load:.6g})")
        raise RuntimeError(f"implicit dynamics: more than {MAX_EVENTS_PER_LOAD} events at "
                           f"t = {t:.6g} s (eps_r {load:.6g})")

    def ramp(self, start: float, end: float, on_state, record_every: float) -> dict:
        """Smooth-step ramp start -> end over ramp_time, hold hold_time; returns end info."""
        o, cont, p = self.o, self.cont, self.cont.problem
        t0_wall = time.perf_counter()
        T, hold, dt0 = o.ramp_time, o.hold_time, o.time_step
        v = np.zeros_like(cont.x.array)
        t, next_record, next_hold = 0.0, record_every, T
        p.metric = self.metric
        p.anchor = cont.x.copy()
        try:
            while t < T + hold - 1e-12:
                dt = min(dt0, T + hold - t)
                x_n = cont.x.array.copy()
                step = (x_n, v, t, start, end)
                for _ in range(8):
                    load = self._set_step(step, dt)
                    ok, n = cont.solve_at(load)
                    self.stats["newton_iterations"] += n
                    if ok:
                        break
                    cont.x.array[:] = x_n
                    dt *= 0.5
                    self.stats["dt_cuts"] += 1
                else:
                    raise RuntimeError(f"implicit dynamics: no convergence at t = {t:.6g} s "
                                       f"(eps_r {load:.6g}) even with dt = {dt:.3g} s")
                if cont.event_hook is not None and cont.event_hook.excess(cont) > 0:
                    dt, load = self._locate(step, dt)
                    self.stats["newton_iterations"] += self._events(load, t + dt)
                v = (cont.x.array - x_n) / dt
                t += dt
                self.stats["time_steps"] += 1
                progress = abs(load - start) / max(abs(end - start), 1e-300)
                in_hold = t >= T - 1e-12
                # record every `record_every` of the load during the ramp, ten times in the hold
                state = None
                if (not in_hold and progress >= next_record - 1e-12) or \
                        (in_hold and t >= next_hold - 1e-12):
                    p.mu = 0.0
                    state = cont.certify(load, n, dt, "dynamic")   # its own tangent, then
                    if not in_hold:
                        next_record = progress + record_every
                    else:
                        next_hold = t + hold / 10 if hold > 0 else float("inf")
                cont.commit()               # every time step commits the internal variables
                if state is not None:
                    on_state(state, t, self.kinetic_energy(v))
        finally:
            p.mu = 0.0
            p.metric = p.free_mask
        self.stats["wall_s"] += time.perf_counter() - t0_wall
        return {"time": t, "kinetic_energy": self.kinetic_energy(v)}
