"""The paper's experiment on the implicit-dynamic path: each level on its own, a smooth-step
contraction ramp and hold from the virgin matrix, then a recovery ramp and hold; each end
state certified and compared with a static re-solve started from it."""
from __future__ import annotations

import time

import numpy as np

from fenics_fiber.experiment.network_report import effects, observables
from fenics_fiber.experiment.records import BranchRecord
from fenics_fiber.io.files import content_hash
from fenics_fiber.scene_schema import LEVEL_DECIMALS


def run_dynamic(prog) -> dict:
    """Each level on its own: smooth-step contraction ramp + hold, then recovery ramp + hold,
    each end state certified and compared with a static re-solve started from it. Dynamic
    branches are recomputed on every invocation (they are deterministic)."""
    from fenics_fiber.solver.dynamics import DynamicPath
    scene, model, cont, progress = prog.scene, prog.model, prog.cont, prog.progress
    dyn = DynamicPath(cont, scene.dynamics)
    records = []
    for level in prog.levels:
        for phase, start, end in (("contraction", 0.0, level), ("recovery", level, 0.0)):
            rec = _dynamic_branch(prog, dyn, phase, level, start, end)
            records.append(rec)
            last = rec["states"][-1]
            sr = rec.get("static_resolve", {})
            progress(f"  {rec['name']}: end energy {last['energy']:.3e}, kinetic "
                     f"{last.get('kinetic_energy', 0):.2e}, max|u| "
                     f"{last['max_displacement']:.3e}; static re-solve: energy "
                     f"{sr.get('static_state', {}).get('energy', float('nan')):.3e}, "
                     f"difference {sr.get('difference_norm', float('nan')):.2e} "
                     f"({100 * sr.get('rigid_fraction', float('nan')):.1f}% rigid) "
                     f"({rec['wall_s']:.1f} s)")
            if rec["error"]:
                break
    prog.timing["dynamics"] = dyn.stats
    summary = [_dynamic_summary(r) for r in records if r["phase"] == "recovery"]
    return prog._document(records, summary, effects(model) | {"path": "implicit dynamics"})


def _dynamic_branch(prog, dyn, phase, level, start, end) -> dict:
    """One dynamic ramp + hold from the current state (zero for a contraction)."""
    model, cont = prog.model, prog.cont
    name = f"dynamic_{phase}_{level:.{LEVEL_DECIMALS}f}"
    prog.store.invocation["computed"].append(name)
    prog.recorder.start(name, phase, level)
    start_w = np.zeros_like(cont.x.array) if phase == "contraction" else cont.x.array.copy()
    if phase == "contraction":
        model.start_from({"w": start_w})       # each level contracts the virgin matrix
    cont.begin(start_w, start)
    cont.restore(start_w, start)
    before, t0 = cont.stats.snapshot(), time.perf_counter()

    def on_state(state, t, kinetic):
        state.extra.update({"time": t, "kinetic_energy": kinetic})
        cont.record(state)

    error, info = None, {}
    on_state(cont.certify(start, 0, 0.0, "initial"), 0.0, 0.0)
    try:
        info = dyn.ramp(start, end, on_state, prog.scene.load.record_every)
    except RuntimeError as err:
        error = {"message": str(err)}
    rec = BranchRecord(name, phase, level, "failed" if error else "complete",
                       [st.to_dict() for st in cont.states], error, content_hash(start_w),
                       **info)
    if not error:
        rec.static_resolve = _end_check(model, cont, end)
        if phase == "recovery":
            rec.perturbation_return = cont.perturbation_return()
    rec.solver = cont.stats.since(before).to_dict()
    rec.wall_s = time.perf_counter() - t0
    record = rec.to_dict()
    prog.store.write(record)
    return record


def _end_check(model, cont, load) -> dict:
    """Static re-solve from the dynamic end state (Newton, then the proximal iteration if
    Newton fails); the difference split into rigid motion."""
    from fenics_fiber.solver.dynamics import rigid_split
    x_dyn = cont.x.array.copy()
    dyn_state = cont.states[-1]
    ok, n, how = cont.relax(load)
    if not ok:
        cont.restore(x_dyn)
        return {"converged": False, "how": how}
    static = cont.certify(load, n, 0.0, "static_resolve")
    static.extra.update(observables(model))
    d = (cont.x.array - x_dyn).reshape(-1, 3)
    u_dyn = x_dyn.reshape(-1, 3)[:, :2]
    split = rigid_split(d[:, :2], d[:, 2], model.X + u_dyn, model.c)
    cont.restore(x_dyn)                   # the dynamic path goes on from its own state
    return {"converged": True, "how": how, "static_state": static.to_dict(), **split,
            "energy_difference": dyn_state.energy - static.energy}


def _dynamic_summary(r: dict) -> dict:
    """The results document's `recoveries` entry of one dynamic recovery record."""
    sr = r.get("static_resolve", {})
    return {"level": r["level"], "status": r["status"],
            "final": {k: r["states"][-1].get(k) for k in
                      ("eps_r", "energy", "kinetic_energy", "residual",
                       "displacement_error_bound", "negative_eigenvalues",
                       "min_eigenvalue", "flagged", "max_displacement",
                       "excess_length_2Lf")},
            "static_resolve": {k: v for k, v in sr.items() if k != "static_state"} | {
                k: sr.get("static_state", {}).get(k)
                for k in ("energy", "max_displacement", "excess_length_2Lf",
                          "negative_eigenvalues", "flagged")},
            "perturbation_return": r.get("perturbation_return"),
            "error": r.get("error")}
