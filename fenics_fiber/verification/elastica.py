"""Exact reference solutions for single Reissner beams (independent of the finite elements).

The planar Reissner beam with a constant internal force F (no distributed load) obeys
    x' = (1+eps) cos(phi) - gamma sin(phi),  y' = (1+eps) sin(phi) + gamma cos(phi),
    EI phi'' = -(x' F_y - y' F_x),
    EA eps = F.(cos phi, sin phi),  GA gamma = F.(-sin phi, cos phi),
with s the reference arc length and phi the absolute section angle. The cantilever and the
column are solved by shooting from the free tip (phi = alpha, phi' = 0) to the clamp
(phi = 0); the toggle frame by a 3-unknown shooting from the support to the apex.
Integration by scipy's DOP853 at rtol 1e-12. Displacements are returned divided by L.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.integrate
import scipy.optimize
import scipy.special

RTOL = 1e-12


def _rhs(F, EA, GA, EI):
    Fx, Fy = F

    def f(s, z):
        phi, m, x, y = z
        c, sn = math.cos(phi), math.sin(phi)
        eps = (Fx * c + Fy * sn) / EA
        gam = (-Fx * sn + Fy * c) / GA
        dx = (1 + eps) * c - gam * sn
        dy = (1 + eps) * sn + gam * c
        return [m, -(dx * Fy - dy * Fx) / EI, dx, dy]
    return f


def _from_tip(alpha, F, L, EA, GA, EI):
    sol = scipy.integrate.solve_ivp(_rhs(F, EA, GA, EI), (L, 0.0), [alpha, 0.0, 0.0, 0.0],
                                    method="DOP853", rtol=RTOL, atol=1e-14)
    return sol.y[:, -1]


def tip_from_force(F, L=1.0, EA=1.0, GA=0.5, EI=1e-4, branch=-1):
    """Tip of a clamped-free beam along +x under a dead tip force F = (F_x, F_y).

    branch: sign of the tip rotation sought (-1 or +1); the first root from zero is taken.
    Returns dict u_x, u_y (divided by L) and theta (rad).
    """
    def clamp_angle(alpha):
        return _from_tip(alpha, F, L, EA, GA, EI)[0]

    grid = branch * np.linspace(1e-6, math.pi - 1e-6, 400)
    vals = [clamp_angle(a) for a in grid]
    for a0, a1, f0, f1 in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if f0 == 0.0 or f0 * f1 < 0:
            alpha = scipy.optimize.brentq(clamp_angle, a0, a1, xtol=1e-15, rtol=1e-15)
            break
    else:
        raise ValueError("no elastica root on this branch")
    _, _, x0, y0 = _from_tip(alpha, F, L, EA, GA, EI)
    # positions were integrated from the tip (origin) back to the clamp
    return {"u_x": (-x0 - L) / L, "u_y": -y0 / L, "theta": alpha}


def cantilever_tip(alpha_load, L=1.0, EA=1.0, GA=0.5, EI=1e-4):
    """Dead tip load along -y with P L^2/EI = alpha_load."""
    if alpha_load == 0:
        return {"u_x": 0.0, "u_y": 0.0, "theta": 0.0}
    return tip_from_force((0.0, -alpha_load * EI / L**2), L, EA, GA, EI, branch=-1)


def inextensible_cantilever_tip(alpha_load):
    """Slender limit (EA, GA -> infinity) of cantilever_tip: Mattiasson's elastica."""
    return cantilever_tip(alpha_load, EA=1e12, GA=1e12, EI=1.0)


def column_critical_load(L=1.0, EA=1.0, GA=0.5, EI=1e-4):
    """Exact critical load of a clamped-free Reissner column under a dead axial tip load.

    Second variation about the straight state (axial strain -P/EA) gives
    P (1 - P/EA) + P^2/GA = pi^2 EI / (4 L^2); the Euler load P_E is its slender limit.
    ValueError where no load is critical: with GA > EA the left side has a largest value,
    1 / (4 (1/EA - 1/GA)), below P_E when 1 + 4 (1/GA - 1/EA) P_E < 0.
    """
    PE = math.pi**2 * EI / (4 * L**2)
    c = 1.0 / GA - 1.0 / EA
    if abs(c) < 1e-300:
        return PE
    disc = 1.0 + 4.0 * c * PE
    if disc < 0:
        raise ValueError(f"this column has no critical load (1 + 4 (1/GA - 1/EA) P_E = "
                         f"{disc:.3g} < 0: GA > EA and EI/L^2 too large)")
    return (-1.0 + math.sqrt(disc)) / (2.0 * c)


def column_tip(ratio, L=1.0, EA=1.0, GA=0.5, EI=1e-4):
    """Post-buckled tip of the clamped-free column at P = ratio * P_cr (buckled upward)."""
    if ratio <= 1.0:
        P = ratio * column_critical_load(L, EA, GA, EI)
        return {"u_x": -P / EA, "u_y": 0.0, "theta": 0.0}
    P = ratio * column_critical_load(L, EA, GA, EI)
    return tip_from_force((-P, 0.0), L, EA, GA, EI, branch=+1)


def inextensible_column_tip(ratio):
    """Euler elastica by elliptic integrals: P/P_E = (2K(k)/pi)^2, k = sin(alpha/2)."""
    if ratio <= 1.0:
        return {"u_x": 0.0, "u_y": 0.0, "theta": 0.0}
    K_target = math.pi / 2 * math.sqrt(ratio)
    m = scipy.optimize.brentq(lambda m: scipy.special.ellipk(m) - K_target, 0.0, 1 - 1e-16,
                              xtol=1e-16)
    K, E, k = scipy.special.ellipk(m), scipy.special.ellipe(m), math.sqrt(m)
    return {"u_x": 2 * E / K - 2.0, "u_y": 2 * k / K, "theta": 2 * math.asin(k)}


def timoshenko_tip_deflection(P, L, EI, GA):
    """Linear Timoshenko cantilever: tip deflection under a transverse tip load P."""
    return P * L**3 / (3 * EI) + P * L / GA


def toggle_apex_load(w, b=1.0, h=0.1, EA=1.0, GA=0.5, EI=1e-4, guess=None):
    """Downward apex load P of a symmetric clamped toggle frame at apex deflection w.

    Half frame: s from the support (0,0) to the apex (b,h); at the apex symmetry demands
    phi = beta (no rotation), x = b; the prescribed deflection gives y = h - w.
    Unknowns: horizontal force H and load P (force on the half at the apex is (H, -P/2))
    and the clamp curvature m0. Returns (P, scaled unknowns) so a caller can continue a path.
    """
    L = math.hypot(b, h)
    beta = math.atan2(h, b)
    f = 10 * EI / L**2           # force scale of the unknowns, for a well-scaled root solve

    def end(u):
        H, P, m0 = u[0] * f, u[1] * f, u[2]
        sol = scipy.integrate.solve_ivp(_rhs((H, -P / 2), EA, GA, EI), (0.0, L),
                                        [beta, m0, 0.0, 0.0], method="DOP853",
                                        rtol=RTOL, atol=1e-14)
        phi, _, x, y = sol.y[:, -1]
        return [phi - beta, (x - b) / L, (y - (h - w)) / L]

    u0 = guess if guess is not None else (0.0, 0.0, 0.0)
    sol = scipy.optimize.root(end, u0, method="hybr", options={"xtol": 1e-13})
    if max(abs(v) for v in end(sol.x)) > 1e-10:
        raise ValueError(f"toggle shooting failed at w={w}: {sol.message}")
    return float(sol.x[1] * f), tuple(sol.x)


def toggle_path(ws, **kw):
    """Apex load along increasing deflections, each solve started from the previous root."""
    out, guess = [], None
    for w in ws:
        P, guess = toggle_apex_load(w, guess=guess, **kw)
        out.append(P)
    return np.array(out)
