"""The event hook between converged steps, on a linear Timoshenko cantilever whose tip
deflection is known exactly: u_tip = lam P (L^3/3EI + L/GA)."""
import pytest
from conftest import SCENES

from fenics_fiber import load_scene
from fenics_fiber.model.beam_scene import BeamModel
from fenics_fiber.solver.continuation import Continuation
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
