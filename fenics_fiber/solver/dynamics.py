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

    def __init__(self, cont, opts: dict):
        self.cont, self.o = cont, opts
        p = cont.problem
        mass = lumped_mass(cont.forms, opts["density"], opts["density"] * opts["rotary_inertia"])
        self.mass = mass
        self.metric = cont.x.duplicate()
        self.metric.setArray(mass * p.free_mask.array)
        self.stats = {"time_steps": 0, "dt_cuts": 0, "newton_iterations": 0, "wall_s": 0.0}

    def kinetic_energy(self, v: np.ndarray) -> float:
        """1/2 v^T M v of the last time step's velocity."""
        return 0.5 * float(v @ (self.mass * v))

    def ramp(self, start: float, end: float, on_state, record_every: float) -> dict:
        """Smooth-step ramp start -> end over ramp_time, hold hold_time; returns end info."""
        o, cont, p = self.o, self.cont, self.cont.problem
        t0_wall = time.perf_counter()
        T, hold, dt0, alpha = o["ramp_time"], o["hold_time"], o["time_step"], o["damping"]
        v = np.zeros_like(cont.x.array)
        t, next_record, next_hold = 0.0, record_every, T
        p.metric = self.metric
        p.anchor = cont.x.copy()
        try:
            while t < T + hold - 1e-12:
                dt = min(dt0, T + hold - t)
                x_n = cont.x.array.copy()
                for _ in range(8):
                    c = 1.0 / dt**2 + alpha / dt
                    p.anchor.array[:] = x_n + v / (1.0 / dt + alpha)
                    p.mu = c
                    load = start + (end - start) * smoothstep((t + dt) / T)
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
