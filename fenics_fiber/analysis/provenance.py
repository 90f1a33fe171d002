"""The provenance text of a figure's or a movie's footer: the solver path and settings, the
inclusions, the fibers and the mechanisms of a resolved network scene."""
from fenics_fiber.scene import inclusion_models


def inclusions_text(s: dict) -> str:
    """The inclusions of a scene for a figure footer: model, and with several, their centres
    and the orders of contraction and recovery."""
    inc, load = s["inclusion"], s["load"]
    centers = inc.get("centers", [[0.0, 0.0]])
    if len(centers) == 1:
        return f"inclusion {inc['model']}"
    kinds = [m if m == "rigid" else f"compliant {r:g}" for m, r in inclusion_models(inc)]
    kind = kinds[0] if len(set(kinds)) == 1 else "/".join(kinds)
    return (f"{len(centers)} {kind} inclusions at {centers} (contracted "
            f"{load.get('contract_order')}, recovered {load.get('recover_order')})")


def settings_text(s: dict) -> str:
    """A resolved network scene's solver path, program, solver settings, inclusions, fibers
    and mechanisms, for a figure's or a movie's footer."""
    sol, load = s["solver"], s["load"]
    path = sol["path"] + (f" (damping {s['dynamics']['damping']}, dt "
                          f"{s['dynamics']['time_step']}, ramp {s['dynamics']['ramp_time']},"
                          f" hold {s['dynamics']['hold_time']})"
                          if sol["path"] == "dynamic" else " continuation")
    program = {"cycles": f"; program cycles ({load.get('cycles')} per level)",
               "train_sweep": f"; program train_sweep (trained {load.get('cycles')} x at "
                              f"{load.get('train_level')})"}.get(load.get("program"), "")
    return (f"{path}{program}; LU {sol['lu']}, rtol {sol['rtol']:g}, displacement_tol "
            f"{sol['displacement_tol']:g}; {inclusions_text(s)}; "
            f"{s['network']['elements_per_segment']} el/segment, EI {s['material']['EI']:g}"
            f"{mechanisms_text(s)}")


def mechanisms_text(s: dict) -> str:
    """The mechanisms of a resolved scene and their settings, for a figure's footer ("" when
    none is on)."""
    plastic = s.get("mechanisms.plasticity", {})
    formation = s.get("mechanisms.formation", {})
    rupture = s.get("mechanisms.rupture", {})
    out = ""
    if plastic.get("enabled"):
        out += (f"; plasticity eps_y {plastic['yield_strain']:g}, H/EA {plastic['hardening']:g}"
                + (", tension only" if plastic["tension_only"] else ""))
    if formation.get("enabled"):
        out += (f"; formation capture {formation['capture_distance']:g} L_f, max angle "
                f"{formation['max_angle']:g} deg, link stiffness "
                f"{formation['link_stiffness']:g}"
                + (", crossings excluded" if formation["exclude_crossings"] else ""))
    if rupture.get("enabled") and rupture.get("applies_to", "formed") == "all":
        out += (f"; rupture of links and joints, {rupture['criterion']} criterion, "
                f"N_c {rupture['critical_force']:g} Euler loads"
                + (f", V_c {rupture['critical_shear']:g}, M_c {rupture['critical_moment']:g}"
                   " EI/L_f" if rupture["criterion"] == "interaction" else ""))
    elif rupture.get("enabled"):
        out += f"; rupture of formed links at {rupture['critical_force']:g} Euler loads"
    return out
