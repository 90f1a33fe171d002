"""Run a single-beam scene (its model: fenics_fiber.model.beam_scene): continuation of the
load parameter lam from 0 to 1 over the scene's load program (and back, with load.unload),
every accepted state certified, written to results and XDMF.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fenics_fiber.io.xdmf import BeamXDMF
from fenics_fiber.model.beam_scene import BeamModel
from fenics_fiber.solver.continuation import Continuation
from fenics_fiber.solver.records import ContinuationError
from fenics_fiber.typed_scene import Scene


class LoadPath:
    """The XDMF time of a single-beam state: the length of the load path sum |d lam| up to
    it, so lam itself while loading and 2 lam_max - lam while unloading. Strictly increasing
    (a state at the previous state's load is written at the next representable time), as
    an XDMF time series needs."""

    def __init__(self):
        self.load, self.length = None, None

    def time(self, load: float) -> float:
        """The time of the next accepted state, at load `load`."""
        if self.load is None:
            self.length = load
        else:
            self.length = max(self.length + abs(load - self.load),
                              np.nextafter(self.length, np.inf))
        self.load = load
        return self.length


def run(scene: Scene, out: Path, comm=MPI.COMM_WORLD) -> dict:
    """Run a single-beam scene; returns the results document (also written by the caller)."""
    timing = {}
    t0 = time.perf_counter()
    model = BeamModel(scene, comm)
    xdmf = BeamXDMF(out / "beam.xdmf", model.mesh, model.forms) if scene.output.xdmf \
        else None
    timing["build"] = time.perf_counter() - t0
    path = LoadPath()

    def on_accept(state):
        state.extra.update(model.observables())
        if "apex_u_y" in model.prescribed:
            state.extra["apex"]["load"] = apex_reaction(model, cont)
        if xdmf is not None:
            xdmf.write(path.time(state.load))

    t0 = time.perf_counter()
    cont = Continuation(model.forms, model.bcs, model.set_load, model.f_ref, scene.solver,
                        comm, on_accept=on_accept)
    timing["compile"] = time.perf_counter() - t0
    error = None
    t0 = time.perf_counter()
    try:
        cont.run(1.0, 0.0)
        if scene.load.unload:
            cont.run(0.0)
    except ContinuationError as err:
        error = err.to_dict()
    timing["solve"] = time.perf_counter() - t0
    if xdmf is not None:
        xdmf.close()
    timing.update({f"solve.{k}": v for k, v in cont.stats.timing.items()})
    states = [s.to_dict() for s in cont.states]
    result = {
        "effects": model.effects,
        "load": model.load_info,
        "timing": timing,
        "solver": cont.stats.summary(model.V.dofmap.index_map.size_global * 3),
        "states": states,
        "error": error,
        "stable": bool(states and states[-1]["stable"]),
    }
    result.update(model.observables())
    return result


def apex_reaction(model: BeamModel, cont: Continuation) -> float:
    """Downward apex load P (force units) carried at the prescribed apex dof."""
    fint = cont.internal_force()
    P = -float(fint.getValue(model.dof("apex", "u_y")))
    fint.destroy()
    return P
