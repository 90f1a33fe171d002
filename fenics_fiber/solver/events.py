"""The event hook between converged steps: where discrete changes of the model (cross-link
formation, rupture, plastic updates) act on a continuation path.

After each converged step the continuation asks its hook how far the new state is past the
hook's criterion (`excess`, > 0: an event is due). If it is, the first load at which the
criterion is exceeded is located by bisection between the last accepted load and the new one
(each trial re-solved from the bisection's lower state), the hook changes the model there
(`apply`), the state is re-solved at the same load, and this repeats while the criterion is
still exceeded (at most MAX_EVENTS_PER_LOAD times). The re-solved state is certified like any
other (`how` = "event") and every event is listed in the solver's events.

A trial without an equilibrium means the path is not continuous at the step's resolution
(e.g. a fold the step stepped over): the continuation then redoes the step shorter, with its
own fold and snap handling. After a jump (a snap, a branch switch), or at the smallest step,
the events apply at the state's own load (`located` = false in their records). See
docs/model.md.
"""
from __future__ import annotations

from typing import Protocol

from fenics_fiber.solver.records import ContinuationError

MAX_EVENTS_PER_LOAD = 100


class EventHook(Protocol):
    """What a mechanism provides to the continuation."""

    tolerance: float      # relative load resolution of a located event

    def excess(self, cont) -> float:
        """How far the current state of `cont` is past the criterion (> 0: an event)."""

    def apply(self, cont) -> dict:
        """Change the model at the current state; returns the event's record ("kind", ...)."""


def locate(cont, hook: EventHook, lam_a: float, x_a, lam_b: float) -> float | None:
    """The load, within hook.tolerance, where the criterion is first exceeded between an
    accepted state (lam_a, x_a; not exceeded) and the current one at lam_b (exceeded).
    Leaves cont at the converged state of the returned load. None (cont back at lam_b's
    state) when a trial found no equilibrium."""
    lo, hi = lam_a, lam_b
    x_lo, x_hi = x_a.copy(), cont.x.array.copy()
    x_b = x_hi.copy()
    tol = hook.tolerance * max(abs(lam_a), abs(lam_b))
    while abs(hi - lo) > tol:
        mid = 0.5 * (lo + hi)
        cont.x.array[:] = x_lo
        ok, _ = cont.solve_at(mid)
        if not ok:
            cont.x.array[:] = x_b
            cont.set_load(lam_b)
            cont.problem.lam = lam_b
            return None
        if hook.excess(cont) > 0:
            hi, x_hi = mid, cont.x.array.copy()
        else:
            lo, x_lo = mid, cont.x.array.copy()
    cont.x.array[:] = x_hi
    cont.set_load(hi)
    cont.problem.lam = hi
    return hi


def handle_events(cont, hook: EventHook, state, lam_a: float, x_a, located: bool = True):
    """The state to accept after a converged step at state.load (see the module doc); None
    when the events could not be located within the step. located = False: apply them at
    state.load (after a jump, or at the smallest step)."""
    if hook.excess(cont) <= 0:
        return state
    load = locate(cont, hook, lam_a, x_a, state.load) if located else state.load
    if load is None:
        return None
    n = 0
    for _ in range(MAX_EVENTS_PER_LOAD):
        record = hook.apply(cont)
        cont.terms_changed()
        cont.stats.events.append({"event": record.get("kind", "event"), "load": load,
                                  "located": located,
                                  **{k: v for k, v in record.items() if k != "kind"}})
        ok, n, _ = cont.relax(load)
        if not ok:
            raise ContinuationError(f"no equilibrium after an event at load {load:.8g}", load,
                                    lam_a)
        if hook.excess(cont) <= 0:
            break
    return cont.certify(load, n, abs(load - lam_a), "event")
