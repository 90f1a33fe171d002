"""The scene schema: every key of a scene file with its type, default, meaning and allowed
values (the one source of keys, ranges and docs: the validation, the typed scene, the key
reference and the suite's fuzzing all read it). Lengths: single beams in any unit; networks
in L_f, the mean segment length.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class Field:
    """One scene key: accepted types, default, meaning and allowed values. `domain` states the
    allowed values as data where they are a range or a set (what tools such as the suite's
    fuzzing draw from): ("number", lo, hi, open_lo, open_hi), ("int", lo, hi) or
    ("choice", options); () for the others (text, booleans, lists with their own check)."""
    kind: type | tuple          # python type(s) accepted
    default: Any
    doc: str
    check: Callable[[Any], bool] | None = None
    allowed: str = ""           # human text for the check
    domain: tuple = ()


def _fmt(x) -> str:
    return f"{x:g}"


def _num(doc, default, lo=-1e6, hi=1e6, open_lo=False, open_hi=False):
    """A finite number in [lo, hi] (a bound is excluded where open_*)."""
    def check(v):
        return (math.isfinite(v) and (v > lo if open_lo else v >= lo)
                and (v < hi if open_hi else v <= hi))
    text = f"a number in {'(' if open_lo else '['}{_fmt(lo)}, {_fmt(hi)}{')' if open_hi else ']'}"
    return Field((int, float), default, doc, check, text, ("number", lo, hi, open_lo, open_hi))


def _positive(doc, default, hi=1e6):
    return _num(doc, default, 0.0, hi, open_lo=True)


def _event_tolerance(mechanism: str) -> Field:
    return _num(f"{mechanism}: relative load resolution of a located event", 1e-6, 1e-12, 1e-2)


def _choice(doc, default, options):
    return Field(str, default, doc, lambda v: v in options, "one of " + ", ".join(options),
                 ("choice", tuple(options)))


def _int(doc, default, lo, hi):
    return Field(int, default, doc, lambda v: lo <= v <= hi,
                 f"an integer in [{lo}, {hi}]", ("int", lo, hi))


def _vector2(doc, default):
    return Field(list, default, doc,
                 lambda v: len(v) == 2 and all(isinstance(c, (int, float))
                                               and not isinstance(c, bool)
                                               and math.isfinite(c) and abs(c) <= 1e6
                                               for c in v)
                 and any(c != 0 for c in v),
                 "a list of two finite numbers (|x| <= 1e6), not both zero")


LEVEL_DECIMALS = 4      # branches are named by their level to this many decimals
MAX_SEED = 2**32 - 1


PROBE_STATES = ("virgin", "contracted", "recovered")


def _levels_ok(v) -> bool:
    if not (1 <= len(v) <= 100 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                       and math.isfinite(x) and 0 < x < 1 for x in v)):
        return False
    named = [round(x, LEVEL_DECIMALS) for x in v]
    return (all(abs(x - n) < 1e-12 for x, n in zip(v, named))
            and len(set(named)) == len(named))


SUPPORTS = ("clamped", "pinned", "free")
ORDERS = ("together", "listed", "reversed")


def _centers_ok(v) -> bool:
    pairs = [tuple(c) for c in v if isinstance(c, list)]
    return (1 <= len(v) <= 20 and len(pairs) == len(v) and len(set(pairs)) == len(v)
            and all(len(c) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                        and math.isfinite(x) and abs(x) <= 1e4 for x in c)
                    for c in pairs))

SCHEMA: dict[str, dict[str, Field]] = {
    "scene": {
        "name": Field(str, "scene", "short name used in outputs"),
        "description": Field(str, "", "free text"),
    },
    "geometry": {
        "type": _choice("what is simulated: a single beam layout or a fiber network", "straight",
                        ("straight", "toggle", "network")),
        "length": _num("straight: beam length L (1e-3 to 1e6: tolerances are absolute, in "
                       "length units)", 1.0, 1e-3, 1e6),
        "angle": _num("straight: beam direction, degrees from +x", 0.0, -360.0, 360.0),
        "half_span": _num("toggle: half span b of the two-member frame", 1.0, 1e-3, 1e6),
        "rise": _num("toggle: apex height h above the supports", 0.1, 1e-3, 1e6),
        "elements": _int("elements per member (P2, 2-point Gauss)", 8, 1, 100000),
    },
    "network": {
        "file": Field(str, "", "a network.geom.json to use instead of generating one, exactly "
                      "as it says: with attachment nodes it is already cut and used as it is; "
                      "without, the inclusion rules are applied around its inclusion centre. "
                      "Its domain_size is used; generator keys are ignored. {seed} in the name "
                      "stands for network.seed (a study of files: one per study seed). Empty: "
                      "generate"),
        "seed": _int("random seed of the network (numpy Generator)", 1, 0, MAX_SEED),
        "generator": _choice("annealing: this project's generator (narrow length distribution, "
                             "many 3-cycles); lab: the Notbohm lab's algorithm rule by rule "
                             "as its code runs (stage by stage against the lab's runs: "
                             "docs/networks.md)", "annealing", ("annealing", "lab")),
        "lab_size": _num("lab generator: side of its square in the lab's units (the lab: 25, "
                         "which becomes ~45-55 L_f before the crop)", 25.0, 5.0, 100.0),
        "domain_size": _num("side of the square domain, L_f", 23.0, 4.0, 400.0),
        "density": _num("realised node density, nodes per L_f^2", 2.0, 0.0, 20.0,
                        open_lo=True),
        "valency": Field(list, [0.76, 0.12, 0.08, 0.04],
                         "annealing generator: probabilities of target valencies 3, 4, 5, ... "
                         "(mean 3.4 by default; the lab generator uses the lab's)",
                         lambda v: 1 <= len(v) <= 20 and all(
                             isinstance(x, (int, float)) and not isinstance(x, bool)
                             and 0 <= x <= 1 for x in v) and sum(v) > 0,
                         "a list of 1 to 20 probabilities in [0, 1] with a positive sum"),
        "candidates": _int("nearest neighbours looked at when linking a node", 200, 3, 10000),
        "anneal_sweeps": _int("simulated-annealing sweeps over all nodes", 200, 0, 100000),
        "anneal_temperature": _num("initial annealing temperature, L_f^2", 1e-3, 0.0, 100.0),
        "straighten": _num("fraction of the way each node moves toward its straightest line",
                           0.5, 0.0, 1.0),
        "crop": _num("fraction cropped from each side of the generated square", 0.15, 0.0, 0.4),
        "min_segment": _num("shortest segment, L_f; shorter ones are contracted (at least "
                            "1e-4: the mesher merges points closer than its tolerance)", 0.05,
                            1e-4, 0.5, open_hi=True),
        "elements_per_segment": _int("beam elements per segment (3-node each)", 2, 1, 64),
        "boundary": _choice("outer boundary: free (the paper) or clamped (u = 0, theta = 0 at "
                            "nodes within 0.5 L_f of the domain edge, the lab's older inputs)",
                            "free", ("free", "clamped")),
    },
    "inclusion": {
        "diameter": _positive("inclusion diameter D, L_f", 2.0, 200.0),
        "centers": Field(list, [[0.0, 0.0]], "inclusion centres [x, y], L_f: one, or several "
                         "inclusions (of inclusion.diameter, or of inclusion.diameters), "
                         "each cut and attached by the same rules (a network file's own "
                         "centres are used when this is left at its default)", _centers_ok,
                         "a list of 1 to 20 distinct [x, y] pairs of finite numbers"),
        "diameters": Field(list, [], "several inclusions: each one's diameter, L_f (empty: "
                           "all inclusion.diameter)",
                           lambda v: len(v) <= 20 and all(
                               isinstance(x, (int, float)) and not isinstance(x, bool)
                               and math.isfinite(x) and 0 < x <= 200 for x in v),
                           "a list of numbers in (0, 200], one per inclusion centre"),
        "strain_ratios": Field(list, [], "several inclusions: each one's strain as a "
                               "fraction of eps_r (its own level program: 0 = a passive "
                               "inclusion that holds its shape); empty: all 1",
                               lambda v: len(v) <= 20 and all(
                                   isinstance(x, (int, float)) and not isinstance(x, bool)
                                   and 0 <= x <= 1 for x in v),
                               "a list of numbers in [0, 1], one per inclusion centre"),
        "levels": Field(list, [], "several inclusions: each one's own level program, a list "
                        "per inclusion of its strain at each of load.levels (between levels "
                        "and back to 0 it follows the straight lines between them; empty: "
                        "strain_ratios x eps_r)",
                        lambda v: len(v) <= 20 and all(
                            isinstance(p, list) and 1 <= len(p) <= 100 and all(
                                isinstance(x, (int, float)) and not isinstance(x, bool)
                                and 0 <= x < 1 for x in p) for p in v),
                        "a list of lists of strains in [0, 1), one list per inclusion centre"),
        "models": Field(list, [], "several inclusions: each one's model, 'rigid' or "
                        "'compliant' (empty: all inclusion.model)",
                        lambda v: len(v) <= 20 and all(x in ("rigid", "compliant") for x in v),
                        "a list of 'rigid' or 'compliant', one per inclusion centre"),
        "stiffness_ratios": Field(list, [], "several compliant inclusions: each one's "
                                  "stiffness ratio (empty: all inclusion.stiffness_ratio)",
                                  lambda v: len(v) <= 20 and all(
                                      isinstance(x, (int, float)) and not isinstance(x, bool)
                                      and 1e-8 <= x <= 1e16 for x in v),
                                  "a list of numbers in [1e-8, 1e16], one per inclusion centre"),
        "model": _choice("rigid: attachment nodes follow u = -eps_r (X - c), theta = 0; "
                         "compliant: elastic disk with a thermal eigenstrain, rigid cross-links",
                         "rigid", ("rigid", "compliant")),
        "stiffness_ratio": _num("compliant: disk Young's modulus x L_f^2 / fiber EA (unit "
                                "thickness, plane stress)", 1e8, 1e-8, 1e16),
        "poisson": _num("compliant: disk Poisson ratio", 0.3, -1.0, 0.5, open_lo=True,
                        open_hi=True),
        "mesh_size": _num("compliant: triangle size in the disk, L_f (0: radius / 4; else "
                          "radius / 100 to radius / 2)", 0.0, 0.0, 100.0),
    },
    "material": {
        "EA": _num("axial stiffness", 1.0, 1e-9, 1e9),
        "GA": _num("shear stiffness", 0.5, 1e-9, 1e9),
        "EI": _num("bending stiffness", 1e-4, 1e-9, 1e9),
    },
    "model": {
        "kinematics": _choice("beam kinematics", "nonlinear", ("nonlinear", "linear")),
        "degree": _int("Lagrange degree of (u_x, u_y, theta)", 2, 1, 3),
        "quadrature_degree": _int("one quadrature degree for all cell terms (2 = 2-point Gauss)",
                                  2, 1, 8),
    },
    "supports": {
        "start": _choice("support at the start node (toggle: both supports)", "clamped",
                         SUPPORTS),
        "end": _choice("support at the end node (straight only)", "free", SUPPORTS),
    },
    "load": {
        "type": _choice("load program", "tip_force",
                        ("tip_force", "compression", "apex_displacement", "end_rotation",
                         "contraction")),
        "levels": Field(list, [0.04, 0.08, 0.12, 0.16, 0.21, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50,
                               0.55, 0.60],
                        "contraction: radial engineering strains eps_r, each recovered to 0",
                        _levels_ok,
                        f"a list of 1 to 100 distinct strains in (0, 1), each with at most "
                        f"{LEVEL_DECIMALS} decimals (branches are named by the level; eps_r = 1 "
                        f"collapses the inclusion)"),
        "record_every": _num("contraction: a state is recorded at least every this much eps_r",
                             0.02, 1e-4, 1.0),
        "recovery": Field(bool, True, "contraction: recover to eps_r = 0 from every level"),
        "program": _choice("contraction: contraction_recovery (contract through every level, "
                           "recover from each); cycles (then, per level, contract again from "
                           "the recovered state to the level and recover, until load.cycles "
                           "cycles); train_sweep (load.cycles cycles to load.train_level, then "
                           "each of load.levels in rising order contracted from the previous "
                           "recovered state and recovered)", "contraction_recovery",
                           ("contraction_recovery", "cycles", "train_sweep")),
        "cycles": _int("contraction, programs cycles (cycles per level, the first the "
                       "contraction_recovery program's) and train_sweep (training cycles)",
                       2, 1, 100),
        "train_level": _num("contraction, program train_sweep: the training level eps_r", 0.3,
                            0.0, 0.95, open_lo=True),
        "contract_order": _choice("contraction, several inclusions: together (every inclusion "
                                  "at eps_r) or one after the other in the order of "
                                  "inclusion.centers (listed) or the reverse (reversed), each "
                                  "to the level while those before it hold theirs",
                                  "together", ORDERS),
        "recover_order": _choice("contraction, several inclusions: the order of the recovery "
                                 "from each level, as contract_order", "together", ORDERS),
        "alpha": _num("tip_force: |P| L^2/EI", 1.0, 0.0, 1e4),
        "direction": _vector2("tip_force: direction of the dead tip force", [0.0, -1.0]),
        "ratio": _num("compression: P/P_cr, P_cr the exact critical load of this model", 1.5,
                      0.0, 100.0),
        "imperfection": _num("compression: transverse tip force as a fraction of P", 0.0,
                             -1.0, 1.0),
        "value": _num("apex_displacement: final downward apex displacement / rise; "
                      "end_rotation: final end rotation, rad", 2.0, 0.0, 1e3),
        "unload": Field(bool, False, "single beams: load to the target, then back to zero "
                        "(residual states of a mechanism)"),
    },
    "solver": {
        "steps": _int("initial number of load steps over the program", 10, 1, 100000),
        "max_step": _num("largest load step (fraction of the program)", 0.25, 0.0, 1.0,
                         open_lo=True),
        "min_step": _num("smallest load step before giving up", 1e-5, 1e-12, 1.0,
                         open_hi=True),
        "grow": _num("step growth factor after fast convergence", 1.5, 1.0, 10.0),
        "cut": _num("step cut factor after a failure", 0.5, 0.01, 0.99),
        "fast_iterations": _int("Newton iterations counted as fast convergence", 6, 1, 1000),
        "max_iterations": _int("Newton iteration limit per step", 25, 2, 1000),
        "rtol": _num("Newton relative tolerance (incremental criterion)", 1e-10, 0.0, 0.1,
                     open_lo=True),
        "atol": _num("Newton absolute tolerance (incremental criterion)", 1e-12, 0.0, 0.1,
                     open_lo=True),
        "displacement_tol": _num("certificate: the Newton correction max |K^-1 r| at the state "
                                 "(its estimated distance to the equilibrium, length units); "
                                 "residual/|lambda_min|, its worst case, is reported beside it",
                                 1e-8, 0.0, 1e-6, open_lo=True),
        "residual_tol": _num("certificate where no eigenvalue is computed (parallel): "
                             "residual / internal force norm", 1e-8, 0.0, 1e-6, open_lo=True),
        "lu": _choice("LU of the Newton solves: MUMPS (pivoting) or PETSc's own with AMD "
                      "ordering (no pivoting; faster)", "petsc", ("mumps", "petsc")),
        "path": _choice("network load path: static continuation, or implicit dynamics with "
                        "the [dynamics] table (each level then contracts and recovers on its "
                        "own ramps)", "static", ("static", "dynamic")),
        "stabilisation": _choice("fallback where plain Newton fails at the minimum step",
                                 "proximal", ("proximal", "none")),
        "proximal_weight": _positive("proximal weight mu relative to EA/L^2", 1e-2, 1e3),
        "corrector_ratio": _positive("largest Newton correction / predicted increment (in L, "
                                     "floor 1e-4) before the step is cut", 1.0, 1e3),
        "stability_retries": _int("shorter retries of a step that lost stability before it "
                                  "counts as a critical point", 3, 0, 20),
        "stability": Field(bool, True, "certify each state: inertia, Newton correction and "
                           "lowest eigenpair from one factorisation of the tangent"),
        "branch_switching": Field(bool, True,
                                  "leave an unstable state along the critical eigenvector"),
        "branch_perturbation": _positive("smallest size of that perturbation (tried x1 and "
                                         "x10), in L", 1e-2, 1.0),
        "critical_tolerance": _positive("relative load tolerance locating critical points",
                                        1e-7, 1e-2),
    },
    "dynamics": {
        "density": _positive("mass per unit volume rho (rho A per length, A = 1); mass-scaled so "
                             "the slowest network mode is fast against the ramp", 1e-4),
        "rotary_inertia": _positive("I/A of the section, L_f^2 (rotary mass rho I)", 1e-4, 1e3),
        "damping": _num("mass-proportional damping alpha, 1/s (the lab's inputs: 0.007)", 0.007,
                        0.0, 1e6),
        "time_step": _positive("backward-Euler time step, s (halved where Newton fails)", 1.0,
                               1e6),
        "ramp_time": _positive("smooth-step load ramp duration, s", 100.0, 1e7),
        "hold_time": _num("hold at the end load after the ramp, s", 100.0, 0.0, 1e7),
    },
    "metrics": {
        "tension_threshold": _num("a segment is in tension (compression) when its length-"
                                  "averaged axial force exceeds this fraction of the largest "
                                  "|force| in the state (round-off alone puts ~30% of an "
                                  "unstressed network 'in tension' without one)", 1e-6,
                                  0.0, 1.0, open_hi=True),
        "force_floor": _num("absolute force floor of that threshold, EA units", 1e-12, 0.0, 1.0),
    },
    "study": {
        "seeds": Field(list, [1, 2, 3, 4, 5, 6, 7, 8],
                       "fenics-fiber study: the network seeds of the ensemble",
                       lambda v: 1 <= len(v) <= 1000 and len(set(v)) == len(v)
                       and all(isinstance(x, int) and not isinstance(x, bool)
                               and 0 <= x <= MAX_SEED for x in v),
                       f"a list of 1 to 1000 distinct integers in [0, {MAX_SEED}]"),
    },
    "mechanisms.plasticity": {
        "enabled": Field(bool, False, "axial elastoplasticity of the fibers with linear "
                         "isotropic hardening (return mapping at the Gauss points, committed at "
                         "accepted states)"),
        "yield_strain": _num("axial yield strain eps_y (yield force EA eps_y)", 0.02, 0.0, 10.0,
                             open_lo=True),
        "hardening": _num("H / EA: slope of the axial force against plastic strain (N = "
                          "EA eps_y + H alpha on the yield surface; 0 = perfectly plastic)",
                          0.1, 0.0, 100.0),
        "tension_only": Field(bool, True, "yield in tension only (collagen fibrils slide under "
                              "tension; compression stays elastic)"),
        "bending": Field(bool, False, "plastic hinges too: the same return mapping on the "
                         "curvature, in both senses, with yield moment yield_moment EI and "
                         "hardening H_b = hardening EI"),
        "yield_moment": _num("bending: M_p / EI, a curvature (1/L_f; 1/length for a single "
                             "beam)", 1.0, 0.0, 1e6, open_lo=True),
    },
    "mechanisms.formation": {
        "enabled": Field(bool, False, "networks: a rigid cross-link forms where two segments "
                         "not joined through a node are pushed closer than capture_distance "
                         "(one per segment pair, stress-free where it forms)"),
        "capture_distance": _num("formation: deformed distance (L_f) below which a link forms",
                                 0.01, 0.0, 1.0, open_lo=True),
        "max_angle": _num("formation: largest angle between the two cells, degrees (90 = any "
                          "angle; smaller = only near-parallel pairs, i.e. bundling)", 90.0, 0.0,
                          90.0, open_lo=True),
        "exclude_crossings": Field(bool, True, "formation: segments that cross in the "
                                   "reference never link (they lie at different heights in a "
                                   "quasi-2D matrix); false bonds them where they cross at "
                                   "the first event"),
        "link_stiffness": _num("formation: penalty stiffness of a rigid link, k_u = value EA / "
                               "L_f and k_t = value EI / L_f (its slip is force / k_u)", 1e6,
                               1.0, 1e10),
        "event_tolerance": _event_tolerance("formation"),
    },
    "mechanisms.rupture": {
        "enabled": Field(bool, False, "networks: a formed cross-link breaks when the force it "
                         "transmits reaches critical_force; with applies_to = 'all' a joint "
                         "of the network also releases a segment end by the criterion"),
        "critical_force": _num("rupture: breaking force in segment Euler loads pi^2 EI / L_f^2",
                               5.0, 0.0, 1e6, open_lo=True),
        "applies_to": _choice("rupture: formed (formed cross-links only; needs "
                              "mechanisms.formation) or all (also the network's joints: each "
                              "segment end at a joint is its own node, welded to the others by "
                              "links of mechanisms.formation.link_stiffness)", "formed",
                              ("formed", "all")),
        "criterion": _choice("rupture of a joint's segment end: axial (|N| >= N_c) or "
                             "interaction ((N/N_c)^2 + (V/V_c)^2 + (M/M_c)^2 >= 1); N, V, M: "
                             "the end's axial force, shear force and moment; formed links "
                             "break by the magnitude of their force", "axial",
                             ("axial", "interaction")),
        "critical_shear": _num("rupture, interaction: V_c in segment Euler loads", 5.0, 0.0,
                               1e6, open_lo=True),
        "critical_moment": _num("rupture, interaction: M_c in EI / L_f", 1.0, 0.0, 1e6,
                                open_lo=True),
        "event_tolerance": _event_tolerance("rupture"),
    },
    "probe": {
        "enabled": Field(bool, False, "networks: probe stiffness of the states of probe.at "
                         "(two extra solves at eps_r +- probe.strain each; rigid inclusions, "
                         "static path)"),
        "strain": _num("probe: the radial strain step d of the central differences (below "
                       "1e-6 they would be round-off)", 0.01, 1e-6, 0.1),
        "at": Field(list, ["virgin", "recovered"], "probe: which states: virgin (the "
                    "reference), contracted (every state with all inclusions at a level, of "
                    "every contraction branch), recovered (the end of every recovery)",
                    lambda v: 1 <= len(v) == len(set(v)) and all(
                        x in PROBE_STATES for x in v),
                    "a list of distinct entries of " + ", ".join(PROBE_STATES)),
    },
    "output": {
        "xdmf": Field(bool, True, "write u, theta, axial force per accepted step to XDMF"),
    },
}
