"""Probe stiffness: the incremental radial stiffness of the matrix seen by the rigid inclusion at
a recorded state, from two extra solves at eps_r +- probe.strain started at that state.

The radial force is the work conjugate of eps_r. The inclusion prescribes u = -eps_r (X - c) at
its attachment nodes, so F = dW/deps_r = -sum_i f_i . (X_i - c), with f_i the internal force
(the reaction) at attachment node i, in EA L_f units (per unit thickness); with several
inclusions, X_i - c_i of its own inclusion times its strain ratio. The probe stiffness
is the central difference (F(eps + d) - F(eps - d)) / 2d. The second difference of the stored
energy, (W(eps + d) - 2 W(eps) + W(eps - d)) / d^2, is reported beside it: the two agree to
O(d^2) on an elastic state (the energy is the stored one: of the fibers and of any
cross-links; the probe has no dead loads). The probe states are certified like any state. They
are not accepted states, so a mechanism's internal variables are not committed by them, and a probe
reads the state out without changing it. Unlike the paper's k, the probe stiffness is defined
on a recovered state with no defects.
"""
from __future__ import annotations

import numpy as np


def radial_force(model, cont) -> float:
    """dW/deps_r at the current state of `cont` (EA L_f units); the reactions include those of
    cross-links whose ends lie on cells at the inclusion."""
    f = model.attachment_forces(cont)
    rate = model.ratios[model.attached_owner, None] * model.attached_offsets   # -du/deps
    return float(-np.sum(f * rate))


def probe(model, cont, arrays: dict, eps: float, strain: float) -> dict:
    """The probe of the state `arrays` (a state file's arrays) at eps_r = eps: the state's
    force and energy, the probe stiffness and its energy check, and the certificates."""
    points = {}
    for name, target in (("minus", eps - strain), ("state", eps), ("plus", eps + strain)):
        cont.restore(model.start_from(arrays))
        ok, n, how = cont.relax(target)
        state = cont.certify(target, n, strain, "probe")
        points[name] = {"eps_r": target, "converged": ok, "certified": ok and state.certified,
                        "stable": ok and bool(state.stable), "energy": state.potential,
                        "force": radial_force(model, cont), "how": how}
    p, m, s = points["plus"], points["minus"], points["state"]
    return {"eps_r": eps, "strain": strain, "force": s["force"], "energy": s["energy"],
            "stiffness": (p["force"] - m["force"]) / (2 * strain),
            "stiffness_from_energy": (p["energy"] - 2 * s["energy"] + m["energy"]) / strain**2,
            "certified": all(q["certified"] for q in points.values()),
            "stable": all(q["stable"] for q in points.values()), "points": points}
