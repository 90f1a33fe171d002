"""The event hook between converged steps, on a linear Timoshenko cantilever whose tip
deflection is known exactly: u_tip = lam P (L^3/3EI + L/GA)."""
import numpy as np
import pytest
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.model.beam_scene import BeamModel
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.solver.events import locate
from fenics_fiber.verification.elastica import timoshenko_tip_deflection

EI, GA = 1e-2, 0.05


class TipThreshold:
    """An event when |u_y(tip)| exceeds `limit`; each event raises the limit by `raise_by`
    (inf: the event fires once)."""

    def __init__(self, model, limit, raise_by=float("inf"), fires_per_load=1):
        self.model, self.limit, self.raise_by = model, limit, raise_by
        self.fires_per_load, self.tolerance, self.seen = fires_per_load, 1e-9, []

    def excess(self, cont):
        return abs(self.model.value("end", "u_y")) - self.limit

    def interior_excess(self, x_a, x_b):
        return -float("inf"), 0.5      # the deflection grows monotonically along the path

    def apply(self, cont):
        self.seen.append((cont.problem.lam, abs(self.model.value("end", "u_y"))))
        if len(self.seen) % self.fires_per_load == 0:
            self.limit += self.raise_by
        return {"kind": "tip_threshold", "deflection": self.seen[-1][1]}


def cantilever(hook_factory):
    s = load_scene(SCENES / "cantilever.toml", ["model.kinematics='linear'",
                                                f"material.EI={EI}", f"material.GA={GA}",
                                                "load.alpha=1.0", "output.xdmf=false"])
    model = BeamModel(s)
    hook = hook_factory(model)
    cont = Continuation(model.forms, model.bcs, model.set_load, model.f_ref, s.solver,
                        model.mesh.comm, event_hook=hook)
    cont.run(1.0, 0.0)
    return cont, hook


def full_deflection():
    return timoshenko_tip_deflection(1.0 * EI, 1.0, EI, GA)     # P = alpha EI / L^2


def test_the_event_is_located_at_the_exact_load():
    limit = 0.37 * full_deflection()
    cont, hook = cantilever(lambda m: TipThreshold(m, limit))
    events = [e for e in cont.stats.events if e["event"] == "tip_threshold"]
    assert len(events) == 1 and len(hook.seen) == 1
    assert events[0]["load"] == pytest.approx(0.37, rel=1e-8)
    at = [s for s in cont.states if s.how == "event"]
    assert len(at) == 1 and at[0].load == events[0]["load"] and at[0].certified
    assert cont.states[-1].load == 1.0                   # the path went on to the end
    loads = [s.load for s in cont.states]
    assert loads == sorted(loads)


def test_an_event_that_still_holds_repeats_at_the_same_load():
    limit = 0.5 * full_deflection()
    cont, hook = cantilever(lambda m: TipThreshold(m, limit, fires_per_load=3))
    events = [e for e in cont.stats.events if e["event"] == "tip_threshold"]
    assert len(events) == 3 and len({e["load"] for e in events}) == 1


def test_several_thresholds_fire_in_order():
    d = full_deflection()
    cont, hook = cantilever(lambda m: TipThreshold(m, 0.2 * d, raise_by=0.3 * d))
    loads = [e["load"] for e in cont.stats.events if e["event"] == "tip_threshold"]
    assert loads == pytest.approx([0.2, 0.5, 0.8], rel=1e-8)


def test_no_hook_no_event():
    cont, _ = cantilever(lambda m: None)
    assert not [s for s in cont.states if s.how == "event"]


class _ScalarPath:
    """A stand-in continuation whose state is its load: solve_at(lam) always converges, to
    x = [lam]; counts the solves."""

    def __init__(self, lam):
        self.x = type("X", (), {"array": np.array([lam], float)})()
        self.problem = type("P", (), {"lam": lam})()
        self.solves = 0

    def solve_at(self, lam):
        self.solves += 1
        self.x.array[:] = lam
        return True, 1

    def set_load(self, lam):
        pass


class _Excess:
    tolerance = 1e-6

    def __init__(self, f):
        self.f = f

    def excess(self, cont):
        return self.f(cont.x.array[0])


@pytest.mark.parametrize("name, f, root, most", [
    ("linear", lambda lam: 3.0 * (lam - 0.3), 0.3, 3),
    ("smooth", lambda lam: np.exp(8 * lam) - np.exp(8 * 0.37), 0.37, 8),
    # a contact that closes fast late in the step: flat, then steep
    ("kinked", lambda lam: max(-0.02, 40 * (lam - 0.45)), 0.45, 2 * 20)])
def test_location_closes_the_bracket_in_few_solves(name, f, root, most):
    """The located load is exceeded and within the tolerance of the root; few solves where
    the excess is smooth (bisection needs 20 here), never more than twice bisection's where
    it is not. Also with the load decreasing (a recovery)."""
    for lam_a, lam_b in ((0.0, 0.5), (0.5, 0.0)):
        g = f if lam_a < lam_b else (lambda lam, f=f: f(0.5 - lam))
        r = root if lam_a < lam_b else 0.5 - root
        cont = _ScalarPath(lam_b)
        load = locate(cont, _Excess(g), lam_a, np.array([lam_a]), lam_b)
        tol = 1e-6 * 0.5
        assert g(load) > 0 and abs(load - r) <= tol and cont.x.array[0] == load, name
        assert cont.solves <= most, (name, cont.solves)


class _CurvedPath(_ScalarPath):
    """A stand-in path whose state is not linear in the load: x = lam + 2 lam^2."""

    def solve_at(self, lam):
        self.solves += 1
        self.x.array[:] = lam + 2 * lam ** 2
        return True, 1


class _ExcessAlong(_Excess):
    """A hook that can evaluate its excess at states between solved ones."""

    def excess_near(self, x_a, x_b):
        return lambda x: self.f(x[0])


@pytest.mark.parametrize("lam_a, lam_b", [(0.0, 0.5), (0.5, 0.0)])
def test_location_from_the_states_between_solves_takes_few_solves(lam_a, lam_b):
    """A contact-like excess, flat beyond both sides of a steep rise, on a curved path: the
    estimate along the interpolant of the solved states closes the bracket in a few solves
    where the excess alone (inverse quadratic interpolation) needs many."""
    x_root = 0.3 + 2 * 0.3 ** 2
    sign = 1.0 if lam_a < lam_b else -1.0
    f = lambda x: float(np.clip(sign * 40 * (x - x_root), -0.02, 1.0))   # noqa: E731
    solves = {}
    for hook in (_Excess(f), _ExcessAlong(f)):
        cont = _CurvedPath(lam_b)
        cont.solve_at(lam_b)
        cont.solves = 0
        load = locate(cont, hook, lam_a, np.array([lam_a + 2 * lam_a ** 2]), lam_b)
        assert f(cont.x.array[0]) > 0 and abs(load - 0.3) <= 1e-6 * 0.5
        solves[type(hook).__name__] = cont.solves
    assert solves["_ExcessAlong"] <= 4 < solves["_Excess"], solves
