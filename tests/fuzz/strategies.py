"""Hypothesis strategies built from the scene schema (fenics_fiber.scene_schema.SCHEMA): every key's
range and choices, so a new key is fuzzed without a new test.

- `valid_value(key)`: a value the schema accepts, drawn from the key's `domain` (log-uniform
  over wide positive ranges); keys without a domain (lists with their own check) keep their
  default unless LIST_VALUES lists valid alternatives.
- `invalid_value(key)`: a value the schema refuses: outside the range, not finite, a wrong
  type, a choice that is not one.
- `small_scene(kind)`: `--set` overrides of every key for a beam or a network scene that is
  small to solve (SMALL narrows the keys that set the size of the work: the domain, the
  step counts, the load levels); every other key spans its schema range.
"""
from __future__ import annotations

import json
import math

from hypothesis import strategies as st

from fenics_fiber.scene_schema import LEVEL_DECIMALS, PROBE_STATES, SCHEMA, Field

KEYS = {f"{sec}.{k}": f for sec, fields in SCHEMA.items() for k, f in fields.items()}

# the size of the work: a network of at most 5 L_f, at most 2 levels, bounded step counts
SMALL = {
    "network.domain_size": ("number", 4.0, 5.0, False, False),
    "network.density": ("number", 1.5, 2.5, False, False),
    "network.lab_size": ("number", 5.0, 12.0, False, False),
    "network.candidates": ("int", 50, 400),
    "network.anneal_sweeps": ("int", 0, 300),
    "network.elements_per_segment": ("int", 1, 2),
    "inclusion.diameter": ("number", 1.0, 1.6, False, False),
    "inclusion.mesh_size": ("number", 0.0, 0.4, False, False),
    "geometry.elements": ("int", 1, 16),
    "load.record_every": ("number", 0.1, 1.0, False, False),
    "load.cycles": ("int", 1, 2),
    "load.train_level": ("number", 0.05, 0.3, False, False),
    "load.value": ("number", 0.0, 20.0, False, False),
    "solver.steps": ("int", 1, 20),
    "solver.max_step": ("number", 0.1, 1.0, False, False),
    "solver.min_step": ("number", 1e-3, 1e-2, False, False),
    "solver.max_iterations": ("int", 5, 20),
    "solver.cut": ("number", 0.1, 0.7, False, False),          # <= 20 cuts to min_step
    "solver.stability_retries": ("int", 0, 3),
    "mechanisms.formation.capture_distance": ("number", 1e-3, 0.01, False, False),
    "mechanisms.formation.event_tolerance": ("number", 1e-6, 1e-2, False, False),
    "mechanisms.rupture.critical_force": ("number", 0.5, 1e6, False, False),
    "mechanisms.rupture.critical_shear": ("number", 0.5, 1e6, False, False),
    "mechanisms.rupture.critical_moment": ("number", 0.1, 1e6, False, False),
    "mechanisms.rupture.event_tolerance": ("number", 1e-6, 1e-2, False, False),
    "dynamics.time_step": ("number", 1.0, 10.0, False, False),
    "dynamics.ramp_time": ("number", 1.0, 20.0, False, False),
    "dynamics.hold_time": ("number", 0.0, 10.0, False, False),
}


@st.composite
def _levels(draw):
    n = draw(st.integers(1, 2))
    grid = [round(k * 10 ** -2, LEVEL_DECIMALS) for k in range(1, 21)]     # (0, 0.2]
    return sorted(draw(st.lists(st.sampled_from(grid), min_size=n, max_size=n, unique=True)))


LIST_VALUES = {
    "load.levels": _levels(),
    "probe.at": st.lists(st.sampled_from(PROBE_STATES), min_size=1, max_size=3, unique=True),
    "load.direction": st.lists(st.floats(-10, 10, allow_nan=False), min_size=2, max_size=2)
    .filter(lambda v: any(c != 0 for c in v)),
}

# held where the scene kind would refuse them (not what is fuzzed: that they are refused is)
BEAM_HOLDS = {"mechanisms.formation.enabled": False, "mechanisms.rupture.enabled": False,
              "probe.enabled": False, "solver.path": "static", "network.file": ""}
NETWORK_HOLDS = {"geometry.type": "network", "load.type": "contraction", "load.unload": False,
                 "network.file": "", "inclusion.centers": [[0.0, 0.0]],
                 "load.contract_order": "together", "load.recover_order": "together"}


def _consistent(v: dict, kind: str) -> dict:
    """The drawn values with the rules between keys kept (scene._check_consistency), so that
    few drawn scenes are refused before they run."""
    if kind == "network":
        if v["load.program"] != "contraction_recovery":
            v["load.recovery"], v["solver.path"] = True, "static"
        if v["probe.enabled"]:
            v["inclusion.model"], v["solver.path"] = "rigid", "static"
        if v["mechanisms.formation.enabled"] or v["mechanisms.rupture.enabled"]:
            v["model.degree"] = 2
        if v["mechanisms.rupture.enabled"] and not v["mechanisms.formation.enabled"]:
            v["mechanisms.rupture.applies_to"] = "all"
        return v
    if v["geometry.type"] == "toggle":
        v["load.type"] = "apex_displacement"
        if v["supports.start"] == "free":
            v["supports.start"] = "clamped"
    elif v["load.type"] == "end_rotation":
        v["supports.start"] = "clamped"
    elif v["load.type"] == "compression":
        v["supports.start"], v["supports.end"] = "clamped", "free"
    if "free" in (v["supports.start"], v["supports.end"]) and v["geometry.type"] == "straight":
        v["supports.start"] = "clamped"           # free-free and pinned-free are mechanisms
    if v["load.type"] not in ("tip_force", "compression"):
        v["load.unload"] = False
    return v


def _number(lo, hi, open_lo, open_hi) -> st.SearchStrategy:
    plain = st.floats(lo, hi, exclude_min=open_lo, exclude_max=open_hi, allow_nan=False,
                      allow_infinity=False)
    edges = [x for x, closed in ((lo, not open_lo), (hi, not open_hi)) if closed]
    parts = [plain] + ([st.sampled_from(edges)] if edges else [])
    floor = lo if lo > 0 else 1e-12
    if hi / floor > 1e3:                             # wide: every decade equally likely
        parts.append(st.floats(math.log10(floor), math.log10(hi)).map(lambda e: 10.0 ** e))
    def inside(v):
        return (v > lo if open_lo else v >= lo) and (v < hi if open_hi else v <= hi)
    return st.one_of(parts).filter(inside)


def _from_domain(field: Field, domain: tuple) -> st.SearchStrategy:
    if domain[0] == "number":
        return _number(*domain[1:])
    if domain[0] == "int":
        return st.integers(domain[1], domain[2])
    return st.sampled_from(domain[1])


_TEXT = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FFF,
                              blacklist_categories=("Cs", "Cc")), max_size=30)


def valid_value(key: str, small: bool = False) -> st.SearchStrategy:
    """A value of `key` that the schema accepts (small: within SMALL's bounds)."""
    field = KEYS[key]
    if small and key in SMALL:
        return _from_domain(field, SMALL[key])
    if field.domain:
        return _from_domain(field, field.domain)
    if field.kind is bool:
        return st.booleans()
    if field.kind is str:
        return _TEXT
    return LIST_VALUES.get(key, st.just(field.default))


def invalid_value(key: str) -> st.SearchStrategy:
    """A value of `key` that the schema refuses."""
    field = KEYS[key]
    d = field.domain
    if d and d[0] == "number":
        lo, hi = d[1], d[2]
        out = [st.floats(max_value=lo, exclude_max=not d[3], allow_nan=False,
                         allow_infinity=False).filter(lambda v: v < lo or (d[3] and v == lo)),
               st.floats(min_value=hi, exclude_min=not d[4], allow_nan=False,
                         allow_infinity=False).filter(lambda v: v > hi or (d[4] and v == hi)),
               st.sampled_from([math.nan, math.inf, -math.inf])]
        return st.one_of(out + [st.sampled_from(["1.0", False, [0.5]])])
    if d and d[0] == "int":
        return st.one_of(st.integers(max_value=d[1] - 1), st.integers(min_value=d[2] + 1),
                         st.sampled_from([d[1] + 0.5, math.nan, "3", True]))
    if d and d[0] == "choice":
        return st.one_of(_TEXT.filter(lambda v: v not in d[1]), st.sampled_from([3, False]))
    if field.kind is bool:
        return st.sampled_from([0, 1, "true", 1.5, []])
    if field.kind is str:
        return st.sampled_from([0, 1.5, True, ["a"]])
    return st.one_of(st.sampled_from(["not a list", 3, 2.5, True]),
                     st.just(["a word", None]).map(lambda v: [v[0]]))


def toml(value) -> str:
    """A value as TOML (what `--set key=value` takes)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


@st.composite
def small_scene(draw, kind: str) -> list[str]:
    """`section.key=value` overrides of every scene key for a small `kind` scene ('beam' or
    'network')."""
    holds = dict(NETWORK_HOLDS if kind == "network" else BEAM_HOLDS)
    if kind == "beam":
        holds["geometry.type"] = draw(st.sampled_from(["straight", "toggle"]))
        holds["load.type"] = draw(st.sampled_from(["tip_force", "compression", "end_rotation"]))
    values = {key: holds[key] if key in holds else draw(valid_value(key, small=True))
              for key in KEYS if key != "study.seeds"}
    return [f"{key}={toml(value)}" for key, value in _consistent(values, kind).items()]
