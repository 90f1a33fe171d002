"""What a network run reports of its model: the observables of each state (displacement,
excess length, force fractions near the inclusion, the mechanisms' measures) and the results
document's `effects` (what was built for the scene)."""
from __future__ import annotations

import numpy as np

from fenics_fiber.analysis.metrics import REGIONS, force_threshold, tension_fraction
from fenics_fiber.model.joints import JOINT_MEASURES
from fenics_fiber.model.link_events import LINK_MEASURES
from fenics_fiber.model.plasticity import BENDING_MEASURES, PLASTIC_MEASURES
from fenics_fiber.network.cut import network_label
from fenics_fiber.network.statistics import statistics as network_statistics
from fenics_fiber.solver.stability import CERTIFICATE_METHOD

REGION = REGIONS[0]     # L_f: the region of excess_length_2Lf and the force fractions


def observables(model, fibers: dict | None = None) -> dict:
    """Scene observables of the current state; `fibers` = its fiber_state(), if at hand."""
    fibers = fibers or model.fiber_state()
    u = fibers["w"].reshape(-1, 3)[:, :2]
    xi, N = fibers["xi"], fibers["N"]
    region = (model.seg_r >= 0) & (model.seg_r < REGION)
    settings = model.scene.metrics
    threshold = force_threshold(N, settings.tension_threshold, settings.force_floor)
    return {"max_displacement": float(np.hypot(*u.T).max()),
            "excess_length_2Lf": float(xi[region].sum()),
            "tension_fraction_2Lf": tension_fraction(N, model.seg_length, region, threshold),
            "compression_fraction_2Lf": tension_fraction(-N, model.seg_length, region,
                                                         threshold),
            "force_threshold": float(threshold),
            **(model.plasticity.measures() if model.plasticity is not None else {}),
            **(model.events.measures() if model.events is not None else {})}

def effects(model) -> dict:
    """The results document's `effects`: what was built for this scene."""
    s = model.scene
    return {"geometry": f"{network_label(s)}, "
                        f"{len(model.net.segments)} segments x "
                        f"{s.network.elements_per_segment} elements",
            "kinematics": s.model.kinematics,
            "forms": ["beam_residual", "beam_jacobian", "strain_energy", "internal_force",
                      "contour_length"]
                     + (["axial_force_output"] if s.output.xdmf else []),
            "supports": f"{s.network.boundary} outer boundary",
            "loads": _load_text(model),
            "stability": CERTIFICATE_METHOD if s.solver.stability
                         else "off",
            "stabilisation": s.solver.stabilisation,
            "inclusion": _inclusion_text(model),
            "network": network_statistics(model.net),
            "metrics": ["max_displacement", "excess_length_2Lf", "tension_fraction_2Lf",
                        "compression_fraction_2Lf"]
                       + list(PLASTIC_MEASURES if model.plasticity else ())
                       + list(BENDING_MEASURES if model.plasticity is not None
                              and model.plasticity.bending else ())
                       + list(LINK_MEASURES if model.links is not None else ())
                       + list(JOINT_MEASURES if model.joints is not None else ()),
            "mechanisms": mechanisms(model)}

def _load_text(model) -> list[str]:
    """effects.loads: how the inclusions are driven."""
    rigid = [m == "rigid" for m, _ in model.models]
    out = []
    if any(rigid):
        nodes = int(np.isin(model.attached_owner, np.flatnonzero(rigid)).sum())
        out.append(f"rigid inclusion{'s' if sum(rigid) > 1 else ''}: prescribed radial "
                   f"contraction at {nodes} attachment nodes")
    if not all(rigid):
        out.append(f"thermal contraction of the elastic inclusion"
                   f"{'s' if len(rigid) - sum(rigid) > 1 else ''}")
    return out

def _inclusion_text(model) -> str:
    """effects.inclusion: the model of each inclusion, and what it was built of."""
    ports = iter(model.ports)
    texts = [f"compliant (stiffness ratio {ratio:g}, condensed at "
             f"{len(next(ports).dofs) // 3} ports)"
             if kind == "compliant" and (model.attached_owner == k).any() else
             "compliant (no ports)" if kind == "compliant" else "rigid"
             for k, (kind, ratio) in enumerate(model.models)]
    if len(model.centers) == 1:
        return texts[0]
    if len(set(texts)) == 1 and texts[0] == "rigid":
        return (f"{len(model.centers)} rigid inclusions at {model.centers.tolist()}, "
                f"diameters {(2 * model.radii).tolist()}")
    return "; ".join(f"inclusion {k + 1} at {c}, diameter {2 * r:g}: {t}" for k, (c, r, t)
                     in enumerate(zip(model.centers.tolist(), model.radii, texts)))

def mechanisms(model) -> list[str]:
    """The mechanisms built for this scene."""
    s = model.scene
    return [name for name, on in (("plasticity", model.plasticity is not None),
                                  ("formation", s.mechanisms.formation.enabled),
                                  ("rupture", s.mechanisms.rupture.enabled)) if on]
