"""The event hook between converged steps: where discrete changes of the model (cross-link
formation, rupture, plastic updates) act on a continuation path.

After each converged step the continuation asks its hook how far the new state is past the
hook's criterion (`excess`, > 0: an event is due). If it is, the first load at which the
criterion is exceeded is located between the last accepted load and the new one (each trial
where the excess changes sign along the interpolant of the solved states, when the hook can
evaluate it there, else inverse quadratic interpolation of the excess, with Brent's
safeguards; each trial re-solved from the bracket's lower state), the hook changes the model
there (`apply`), the state is re-solved at the same load (unless the change leaves it an
equilibrium), and this repeats while the criterion is still exceeded (at most
MAX_EVENTS_PER_LOAD times). The re-solved state is certified like any other (`how` =
"event") and every event is listed in the solver's events.

A trial without an equilibrium means the path is not continuous at the step's resolution
(e.g. a fold the step stepped over): the continuation then redoes the step shorter, with its
own fold and snap handling. After a jump (a snap, a branch switch), or at the smallest step,
the events apply at the state's own load (`located` = false in their records). A criterion
exceeded only inside a step (a contact that comes and goes) is caught by the hook's
interior_excess on the straight line between the two states, confirmed by a solve. See
docs/model.md.
"""
from __future__ import annotations

from typing import Protocol

import scipy.optimize

from fenics_fiber.solver.records import ContinuationError

MAX_EVENTS_PER_LOAD = 100


class EventHook(Protocol):
    """What a mechanism provides to the continuation."""

    tolerance: float      # relative load resolution of a located event

    def excess(self, cont) -> float:
        """How far the current state of `cont` is past the criterion (> 0: an event)."""

    def apply(self, cont) -> dict:
        """Change the model at the current state; returns the event's record ("kind", ...)."""

    def interior_excess(self, x_a, x_b) -> tuple[float, float]:
        """The largest excess between two states along the straight line joining them, and
        the fraction of the way where it is (an event the end states do not show)."""

    # optional: excess_near(x_a, x_b) -> (state -> the excess there, for states near the
    # line from x_a to x_b) or None: the estimate between solved states (`_estimate`);
    # keeps_equilibrium(record) -> bool: the change applied leaves the state an equilibrium
    # (its residual unchanged), so it is not re-solved


def _trial(lo: float, hi: float, f_lo: float, f_hi: float, third, tol: float,
           bisect: bool) -> float:
    """The next trial load in the bracket lo (f_lo <= 0) .. hi (f_hi > 0), either direction:
    inverse quadratic interpolation of the excess through the ends and `third` (lam, f: the
    end the last trial replaced) where their excesses differ, else the secant of the ends;
    the midpoint when that falls outside the bracket or `bisect`. A trial is kept at least
    tol / 2 inside the bracket, so that an estimate within tol of the root closes it."""
    width = hi - lo
    if bisect or not f_hi > f_lo:
        return lo + 0.5 * width
    t = f_lo / (f_lo - f_hi)                       # the secant, in (0, 1)
    if third is not None:
        c, f_c = third
        if f_c != f_lo and f_c != f_hi:
            x = (lo * f_hi * f_c / ((f_lo - f_hi) * (f_lo - f_c))
                 + hi * f_lo * f_c / ((f_hi - f_lo) * (f_hi - f_c))
                 + c * f_lo * f_hi / ((f_c - f_lo) * (f_c - f_hi)))
            t = (x - lo) / width
    if not 0.0 <= t <= 1.0:                        # outside, or not a number
        return lo + 0.5 * width
    margin = min(0.5 * tol / abs(width), 0.5)
    return lo + min(max(t, margin), 1.0 - margin) * width


def _interpolant(points):
    """lam -> the state at lam on the Lagrange polynomial through the (lam, state) points."""
    def at(lam: float):
        out = 0.0
        for i, (lam_i, x_i) in enumerate(points):
            weight = 1.0
            for j, (lam_j, _) in enumerate(points):
                if j != i:
                    weight *= (lam - lam_j) / (lam_i - lam_j)
            out = out + weight * x_i
        return out
    return at


def _estimate(excess_at, points, lo: float, hi: float, tol: float) -> float | None:
    """Where in the bracket lo .. hi the excess (excess_at: state -> excess) along the
    interpolant of the solved states `points` changes sign (Brent's root finder to tol / 8):
    an estimate that needs no solve. None when its sign does not change across the
    bracket."""
    curve = _interpolant(points)

    def g(lam: float) -> float:
        return excess_at(curve(lam))
    a, b = min(lo, hi), max(lo, hi)
    g_a, g_b = g(a), g(b)
    if not (g_a <= 0.0 < g_b or g_b <= 0.0 < g_a):
        return None
    return float(scipy.optimize.brentq(g, a, b, xtol=tol / 8))


def _near_estimate(estimate: float, lo: float, hi: float, tol: float,
                   moved: float | None) -> float:
    """The trial for an estimated root: tol / 4 beyond it away from the end the last trial
    moved (`moved`), so that an estimate that close puts the trial on the root's other side,
    kept tol / 2 inside the bracket."""
    trial = estimate
    if moved is not None:
        trial += 0.25 * tol * (1.0 if moved < estimate else -1.0)
    a, b = min(lo, hi), max(lo, hi)
    margin = min(0.5 * tol, 0.5 * (b - a))
    return min(max(trial, a + margin), b - margin)


def locate(cont, hook: EventHook, lam_a: float, x_a, lam_b: float) -> float | None:
    """The load, within hook.tolerance, where the criterion is first exceeded between an
    accepted state (lam_a, x_a; not exceeded) and the current one at lam_b (exceeded).
    Leaves cont at the converged state of the returned load. None (cont back at lam_b's
    state) when a trial found no equilibrium.

    Each trial is the root of the excess along the interpolant of the bracket's solved
    states (_estimate) where the hook can evaluate it, else inverse quadratic interpolation
    of the excess (_trial); Brent's safeguards: a midpoint unless every two trials at least
    halve the bracket, and after a trial that found no equilibrium; a midpoint without one
    ends the search (None). Each trial is re-solved from the bracket's lower state."""
    lo, hi = lam_a, lam_b
    x_lo, x_hi = x_a.copy(), cont.x.array.copy()
    x_b = x_hi.copy()
    f_hi = hook.excess(cont)
    cont.x.array[:] = x_lo
    f_lo = min(hook.excess(cont), 0.0)
    tol = hook.tolerance * max(abs(lam_a), abs(lam_b))
    near = getattr(hook, "excess_near", None)
    excess_at = near(x_lo, x_hi) if near is not None else None   # its candidates: once
    # third: the end the last trial replaced, (load, excess, state); moved: that trial's load
    third, widths, bisect, moved = None, [abs(hi - lo)], False, None
    while abs(hi - lo) > tol:
        mid = None
        if not bisect and excess_at is not None:
            points = [(lo, x_lo), (hi, x_hi)] + ([third[::2]] if third is not None else [])
            estimate = _estimate(excess_at, points, lo, hi, tol)
            if estimate is not None:
                mid = _near_estimate(estimate, lo, hi, tol, moved)
        if mid is None:
            mid = _trial(lo, hi, f_lo, f_hi, third and third[:2], tol, bisect)
        cont.x.array[:] = x_lo
        ok, _ = cont.solve_at(mid)
        if not ok and not bisect:          # a far trial: the midpoint is nearer x_lo
            bisect = True
            continue
        if not ok:
            cont.x.array[:] = x_b
            cont.set_load(lam_b)
            cont.problem.lam = lam_b
            return None
        f = hook.excess(cont)
        if f > 0:
            third = (hi, f_hi, x_hi)
            hi, x_hi, f_hi = mid, cont.x.array.copy(), f
        else:
            third = (lo, f_lo, x_lo)
            lo, x_lo, f_lo = mid, cont.x.array.copy(), f
        moved = mid
        widths.append(abs(hi - lo))
        bisect = len(widths) > 2 and widths[-1] > 0.5 * widths[-3]
    cont.x.array[:] = x_hi
    cont.set_load(hi)
    cont.problem.lam = hi
    return hi


def _passing_event(cont, hook: EventHook, lam_a: float, x_a, lam_b: float) -> float | None:
    """A criterion exceeded inside the step only (a contact that comes and goes): the load
    of a solved state inside the step where it is exceeded (cont left there), or None (cont
    back at lam_b's state). The hook's interior_excess points to where, from the straight
    line between the two states; a solve there tells whether it is real."""
    x_b = cont.x.array.copy()
    peak, t = hook.interior_excess(x_a, x_b)
    if peak <= 0:
        return None
    lam = lam_a + t * (lam_b - lam_a)
    cont.x.array[:] = (1 - t) * x_a + t * x_b
    ok, _ = cont.solve_at(lam)
    if ok and hook.excess(cont) > 0:
        return lam
    cont.x.array[:] = x_b
    cont.set_load(lam_b)
    cont.problem.lam = lam_b
    return None


def handle_events(cont, hook: EventHook, state, lam_a: float, x_a, located: bool = True):
    """The state to accept after a converged step at state.load (see the module doc); None
    when the events could not be located within the step. located = False: apply them at
    state.load (after a jump, or at the smallest step)."""
    lam_b = state.load
    if hook.excess(cont) <= 0:
        lam_b = _passing_event(cont, hook, lam_a, x_a, state.load) if located else None
        if lam_b is None:
            return state
    load = locate(cont, hook, lam_a, x_a, lam_b) if located else lam_b
    if load is None:
        return None
    n = 0
    keeps = getattr(hook, "keeps_equilibrium", None)
    for _ in range(MAX_EVENTS_PER_LOAD):
        record = hook.apply(cont)
        cont.terms_changed()
        cont.stats.events.append({"event": record.get("kind", "event"), "load": load,
                                  "located": located,
                                  **{k: v for k, v in record.items() if k != "kind"}})
        ok, n = (True, 0) if keeps is not None and keeps(record) else cont.relax(load)[:2]
        if not ok:
            raise ContinuationError(f"no equilibrium after an event at load {load:.8g}", load,
                                    lam_a)
        if hook.excess(cont) <= 0:
            break
    return cont.certify(load, n, abs(load - lam_a), "event")
