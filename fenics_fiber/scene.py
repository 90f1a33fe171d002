"""Scene files: TOML in, a validated, fully resolved nested dict out.

A scene says what is simulated and nothing else is built. Every key has a type, a default and
a finite allowed range; an unknown key, a wrong type, a non-finite or impossible value raises
SceneError naming the key and what is allowed. Single beams: lengths in any unit, the beam
length L given by geometry.length. Networks: every length is in L_f, the mean segment length,
which is the unit (the generator scales its networks to mean segment length 1).
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.inputs import read_input
from fenics_fiber.scene_schema import SCHEMA, Field


class SceneError(FenicsFiberError, ValueError):
    """Bad scene input; str() is one line naming the key and what is allowed."""

    def __init__(self, key: str, allowed: str, got: Any = None):
        self.key = key
        msg = f"scene key '{key}': {allowed}"
        if got is not None:
            msg += f" (got {got!r})"
        super().__init__(msg)




def defaults() -> dict:
    """Every scene key at its default."""
    return {sec: {k: copy.deepcopy(f.default) for k, f in fields.items()}
            for sec, fields in SCHEMA.items()}


def _check(key: str, field: Field, value: Any) -> Any:
    kinds = field.kind if isinstance(field.kind, tuple) else (field.kind,)
    ok_type = isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds)
    if not ok_type:
        names = " or ".join("number" if k in (int, float) else k.__name__ for k in kinds)
        raise SceneError(key, f"expected {field.allowed or names}", value)
    if field.check is not None and not field.check(value):
        raise SceneError(key, f"must be {field.allowed}", value)
    return float(value) if float in kinds and not isinstance(value, bool) else value


def resolve(raw: dict) -> dict:
    """Merge raw scene data over the defaults, validating every key."""
    scene = defaults()
    for sec, table in _flatten(raw).items():
        if sec not in SCHEMA:
            raise SceneError(sec, "unknown section; allowed: " + ", ".join(SCHEMA))
        if not isinstance(table, dict):
            raise SceneError(sec, "must be a table")
        for key, value in table.items():
            full = f"{sec}.{key}"
            if key not in SCHEMA[sec]:
                raise SceneError(full, "unknown key; allowed: " + ", ".join(SCHEMA[sec]))
            scene[sec][key] = _check(full, SCHEMA[sec][key], value)
    _check_consistency(scene)
    return scene


def _flatten(raw: dict) -> dict:
    """Nested TOML tables of dotted sections ([mechanisms.plasticity] is {"mechanisms":
    {"plasticity": ...}}) under their dotted names."""
    out = {}
    for sec, table in raw.items():
        nested = sec not in SCHEMA and any(name.startswith(sec + ".") for name in SCHEMA)
        if not nested:
            out[sec] = table
            continue
        if not isinstance(table, dict):
            raise SceneError(sec, "must be a table")
        for sub, inner in table.items():
            out[f"{sec}.{sub}"] = inner
    return out


def _check_consistency(s: dict) -> None:
    g, load = s["geometry"], s["load"]
    if s["solver"]["min_step"] > s["solver"]["max_step"]:
        raise SceneError("solver.min_step", "must not exceed solver.max_step")
    dyn = s["dynamics"]
    if s["solver"]["path"] == "dynamic" and \
            (dyn["ramp_time"] + dyn["hold_time"]) / dyn["time_step"] > 1e6:
        raise SceneError("dynamics.time_step", "(ramp_time + hold_time) / time_step must not "
                         "exceed 1e6 time steps", dyn["time_step"])
    _check_beam_loads(s)
    if (g["type"] == "network") != (load["type"] == "contraction"):
        raise SceneError("load.type", "a network takes load.type = 'contraction', and only a "
                         "network does", load["type"])
    if g["type"] == "network":
        net, inc = s["network"], s["inclusion"]
        check_network_files(s, [net["seed"]])
        if inc["diameter"] >= 0.5 * net["domain_size"]:
            raise SceneError("inclusion.diameter", f"must be smaller than half the domain "
                             f"(network.domain_size = {net['domain_size']:g})", inc["diameter"])
        sizes = inc["diameters"] or [inc["diameter"]]
        if 0 < inc["mesh_size"] < min(sizes) / 200 or inc["mesh_size"] > min(sizes) / 4:
            raise SceneError("inclusion.mesh_size", "must be 0 (radius / 4) or between radius "
                             "/ 100 (finer costs more than the network) and radius / 2 (the "
                             "disk needs interior nodes)", inc["mesh_size"])
        if inc["diameter"] <= 2 * net["min_segment"]:
            raise SceneError("inclusion.diameter", "must exceed twice network.min_segment",
                             inc["diameter"])
        _check_inclusions(s)
    if s["probe"]["enabled"] and not (
            g["type"] == "network" and s["solver"]["path"] == "static"
            and all(m == "rigid" for m, _ in inclusion_models(s["inclusion"]))
            and not s["inclusion"]["levels"]):
        raise SceneError("probe.enabled", "needs a network with rigid inclusions whose "
                         "strains are proportional to eps_r (no inclusion.levels) on the "
                         "static path")
    if load["unload"] and load["type"] not in ("tip_force", "compression"):
        raise SceneError("load.unload", "is defined for the tip_force and compression loads")
    if load["program"] != "contraction_recovery" and g["type"] == "network" and not (
            load["recovery"] and s["solver"]["path"] == "static"):
        raise SceneError("load.program", f"{load['program']} needs load.recovery = true and "
                         "solver.path = 'static'", load["program"])
    _check_link_mechanisms(s)


def _check_beam_loads(s: dict) -> None:
    """The single-beam loads and supports that make a defined problem."""
    g, load, sup = s["geometry"], s["load"], s["supports"]
    if load["type"] == "end_rotation" and not (g["type"] == "straight" and
                                               sup["start"] == "clamped"):
        raise SceneError("load.type", "end_rotation needs a straight beam with "
                         "supports.start = 'clamped'")
    if load["type"] == "apex_displacement" and g["type"] != "toggle":
        raise SceneError("load.type", "apex_displacement needs geometry.type = 'toggle'")
    if g["type"] == "toggle":
        if load["type"] != "apex_displacement":
            raise SceneError("load.type", "a toggle frame takes load.type = 'apex_displacement'")
        if sup["start"] == "free":
            raise SceneError("supports.start", "a toggle frame needs clamped or pinned supports")
    if load["type"] == "compression" and not (sup["start"] == "clamped" and sup["end"] == "free"):
        raise SceneError("load.type", "compression (P/P_cr) is defined for a clamped-free "
                         "column: supports.start = 'clamped', supports.end = 'free'")
    if load["type"] == "compression" and g["type"] == "straight":
        from fenics_fiber.verification.elastica import column_critical_load
        mat = s["material"]
        try:
            column_critical_load(g["length"], mat["EA"], mat["GA"], mat["EI"])
        except ValueError as err:
            raise SceneError("load.type", f"compression takes P = load.ratio x P_cr, but {err}"
                             ) from None
    if g["type"] == "straight" and sup["start"] == "free" and sup["end"] == "free":
        raise SceneError("supports", "a straight beam free at both ends has no support")
    if g["type"] == "straight" and {sup["start"], sup["end"]} == {"pinned", "free"}:
        raise SceneError("supports", "a straight beam pinned at one end and free at the other "
                         "is a mechanism (it turns about the pin): clamp one end, or support "
                         "both")


def inclusion_models(inc: dict) -> list[tuple[str, float]]:
    """(model, stiffness ratio) of every inclusion of a resolved `inclusion` table (also of
    one resolved before these keys existed)."""
    n = len(inc.get("centers", [[0.0, 0.0]]))
    return list(zip(inc.get("models") or [inc["model"]] * n,
                    inc.get("stiffness_ratios") or [inc["stiffness_ratio"]] * n))


def _check_inclusions(s: dict) -> None:
    """Several inclusions: inside the domain, apart, one entry each; orders only with several."""
    inc, net, load = s["inclusion"], s["network"], s["load"]
    inc["centers"] = [[float(x) for x in c] for c in inc["centers"]]
    several = len(inc["centers"]) > 1
    sizes = inc["diameters"]
    if sizes and (len(sizes) != len(inc["centers"]) or not several):
        raise SceneError("inclusion.diameters", "needs several inclusions: one diameter per "
                         "inclusion.centers entry", sizes)
    for d in sizes:
        if not (2 * net["min_segment"] < d < 0.5 * net["domain_size"]):
            raise SceneError("inclusion.diameters", "each must exceed twice "
                             "network.min_segment and be smaller than half the domain", d)
    inc["diameters"] = [float(d) for d in sizes]
    radii = [0.5 * d for d in sizes] or [0.5 * inc["diameter"]] * len(inc["centers"])
    half = 0.5 * net["domain_size"]
    for c, R in zip(inc["centers"], radii):
        if max(abs(c[0]), abs(c[1])) + R > half - 1.0:
            raise SceneError("inclusion.centers", f"every inclusion must lie 1 L_f or more "
                             f"inside the {net['domain_size']:g} L_f domain", c)
    for i, (a, ra) in enumerate(zip(inc["centers"], radii)):
        for b, rb in zip(inc["centers"][:i], radii):
            if math.dist(a, b) - ra - rb <= 2 * net["min_segment"]:
                raise SceneError("inclusion.centers", "inclusions must be more than 2 "
                                 "network.min_segment apart (surface to surface)", [b, a])
    for key in ("models", "stiffness_ratios"):
        if inc[key] and (len(inc[key]) != len(inc["centers"]) or not several):
            raise SceneError(f"inclusion.{key}", "needs several inclusions: one entry per "
                             "inclusion.centers entry", inc[key])
    inc["stiffness_ratios"] = [float(x) for x in inc["stiffness_ratios"]]
    ratios = inc["strain_ratios"]
    if ratios and (len(ratios) != len(inc["centers"]) or not several or max(ratios) == 0):
        raise SceneError("inclusion.strain_ratios", "needs several inclusions: one ratio per "
                         "inclusion.centers entry, not all 0", ratios)
    inc["strain_ratios"] = [float(x) for x in ratios]
    _check_inclusion_levels(s)
    ordered = [k for k in ("contract_order", "recover_order") if load[k] != "together"]
    if ordered and not several:
        raise SceneError(f"load.{ordered[0]}", "orders need several inclusion.centers")
    if ordered and (load["program"] != "contraction_recovery"
                    or s["solver"]["path"] != "static"):
        raise SceneError(f"load.{ordered[0]}", "is for the contraction_recovery program on "
                         "the static path")


def _check_inclusion_levels(s: dict) -> None:
    """inclusion.levels: a program per inclusion, as long as load.levels, for the programs
    whose levels are load.levels."""
    inc, load = s["inclusion"], s["load"]
    programs = inc["levels"]
    if not programs:
        return
    if len(programs) != len(inc["centers"]) or len(programs) < 2:
        raise SceneError("inclusion.levels", "needs several inclusions: one list per "
                         "inclusion.centers entry", programs)
    if any(len(p) != len(load["levels"]) for p in programs):
        raise SceneError("inclusion.levels", f"each list needs one strain per load.levels "
                         f"entry ({len(load['levels'])})", programs)
    if inc["strain_ratios"]:
        raise SceneError("inclusion.levels", "replaces inclusion.strain_ratios: give one of "
                         "them")
    if max(max(p) for p in programs) == 0:
        raise SceneError("inclusion.levels", "all 0: no inclusion contracts", programs)
    if load["program"] == "train_sweep":
        raise SceneError("inclusion.levels", "is for the contraction_recovery and cycles "
                         "programs (train_sweep's training level is not a load.levels entry)")
    inc["levels"] = [[float(x) for x in p] for p in programs]


def _check_link_mechanisms(s: dict) -> None:
    formation, rupture = s["mechanisms.formation"], s["mechanisms.rupture"]
    for name, table in (("formation", formation), ("rupture", rupture)):
        if not table["enabled"]:
            continue
        key = f"mechanisms.{name}.enabled"
        if s["geometry"]["type"] != "network":
            raise SceneError(key, "needs geometry.type = 'network'")
    if (formation["enabled"] or rupture["enabled"]) and s["model"]["degree"] != 2:
        raise SceneError("model.degree", "cross-links and joints (mechanisms.formation, "
                         "mechanisms.rupture) are built on the 3-node cells of the P2 beam: "
                         "they need model.degree = 2", s["model"]["degree"])
    if rupture["enabled"] and not formation["enabled"] and rupture["applies_to"] == "formed":
        raise SceneError("mechanisms.rupture.enabled", "with applies_to = 'formed' it breaks "
                         "formed cross-links only, so it needs mechanisms.formation.enabled = "
                         "true")


def _run_settings(scene: dict) -> dict:
    """The settings "the same run" compares: every one that differs from its default, except
    load.levels and the study table (they decide which branches and seeds exist, not what one
    computes). A key added to the schema later, at its default, changes nothing."""
    d = defaults()
    return {sec: {k: v for k, v in vals.items() if v != d.get(sec, {}).get(k)
                  and not (sec == "load" and k == "levels")}
            for sec, vals in scene.items() if sec != "study" and isinstance(vals, dict)}


def fingerprint(scene: dict) -> str:
    """A hash of the run settings (_run_settings)."""
    return hashlib.sha1(json.dumps(_run_settings(scene), sort_keys=True).encode()).hexdigest()


def network_file(scene: dict, seed: int | None = None) -> str:
    """The scene's network file with {seed} replaced by `seed` (default network.seed); ""
    to generate."""
    p = scene["network"]
    return p["file"].replace("{seed}", str(p["seed"] if seed is None else seed))


def check_network_files(scene: dict, seeds: list) -> None:
    """SceneError naming the first of the seeds whose network file does not exist."""
    template = scene["network"]["file"]
    for seed in seeds if template else []:
        path = network_file(scene, seed)
        if not Path(path).is_file():
            raise SceneError("network.file", "must name an existing network.geom.json" +
                             (f" (for seed {seed})" if "{seed}" in template else ""), path)


def run_identity(scene: dict) -> str:
    """The one definition of "the same run" (for `run` reuse and `study` skips): the
    fingerprint plus the content of the network file, if one is used."""
    path = network_file(scene) if scene["geometry"]["type"] == "network" else ""
    if not path:
        return fingerprint(scene)
    try:
        content = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as err:
        raise SceneError("network.file", f"cannot read it ({err.strerror})", path) from None
    return fingerprint(scene) + "+" + content


def differing_keys(a: dict, b: dict) -> list[str]:
    """section.key of every run setting that differs between two resolved scenes."""
    sa, sb = _run_settings(a), _run_settings(b)
    return [f"{sec}.{k}" for sec in sorted(set(sa) | set(sb))
            for k in sorted(set(sa.get(sec, {})) | set(sb.get(sec, {})))
            if sa.get(sec, {}).get(k) != sb.get(sec, {}).get(k)]


def parse_override(text: str) -> tuple[str, Any]:
    """'section.key=value' with a TOML value; bare words become strings."""
    if "=" not in text:
        raise SceneError(text, "an override must look like section.key=value")
    key, value = text.split("=", 1)
    key = key.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key, parsed


def apply_overrides(raw: dict, overrides: list[str]) -> dict:
    """The raw scene with `section.key=value` overrides applied (not yet validated)."""
    raw = copy.deepcopy(raw)
    for text in overrides:
        key, value = parse_override(text)
        parts = key.split(".")
        if len(parts) not in (2, 3):
            raise SceneError(key, "an override key must be section.key")
        if len(parts) == 3 and ".".join(parts[:2]) not in SCHEMA:
            raise SceneError(".".join(parts[:2]), "unknown section; allowed: " + ", ".join(SCHEMA))
        table = raw
        for name in parts[:-1]:
            table = table.setdefault(name, {})
            if not isinstance(table, dict):
                raise SceneError(name, "must be a table")
        table[parts[-1]] = value
    return raw


def load(path: str | Path, overrides: list[str] = ()) -> dict:
    """Read, override and validate a scene file."""
    path = Path(path)
    if not path.exists():
        raise SceneError(str(path), "scene file not found")

    def parse(data: bytes) -> dict:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise SceneError(str(path), "scene file is not UTF-8 text") from None
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise SceneError(str(path), f"not valid TOML: {err}") from None
    raw = read_input(path, parse, lambda why: SceneError(str(path), f"scene file {why}"),
                     "scene file (UTF-8 TOML)")
    if not raw:
        raise SceneError(str(path), "scene file is empty: it must at least give "
                         "[geometry] type")
    return resolve(apply_overrides(raw, list(overrides)))


def reference_text() -> str:
    """Markdown table of every scene key (for docs/scene-reference.md)."""
    rows = ["| key | default | allowed | meaning |", "|---|---|---|---|"]
    for sec, fields in SCHEMA.items():
        for key, f in fields.items():
            rows.append(f"| `{sec}.{key}` | `{f.default!r}` | {f.allowed or '-'} | {f.doc} |")
    return "\n".join(rows)
