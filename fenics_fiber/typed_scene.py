"""A validated scene as typed, read-only sections: `scene.network.seed`,
`scene.mechanisms.plasticity.enabled`. The section classes are generated from the one schema
(`scene_schema.SCHEMA`: keys, defaults, ranges and docs); a Scene is made only by validating
(a file,
a dict, or `replace` of another Scene), so every Scene is a scene the command line accepts."""
from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

from fenics_fiber import scene as schema


def _frozen(value):
    """Lists as tuples (a frozen section holds no mutable value)."""
    return tuple(_frozen(v) for v in value) if isinstance(value, list) else value


def _section_class(name: str, fields: dict) -> type:
    cls = dataclasses.make_dataclass(
        "".join(p.capitalize() for p in name.replace(".", "_").split("_")) + "Section",
        [(key, Any) for key in fields], frozen=True)
    cls.__doc__ = f"Scene section [{name}]: " + "; ".join(
        f"{key}: {f.doc}" for key, f in fields.items())
    return cls


SECTIONS = {name: _section_class(name, fields) for name, fields in schema.SCHEMA.items()}
_GROUPS = sorted({name.split(".")[0] for name in SECTIONS if "." in name})
GROUPS = {g: dataclasses.make_dataclass(
    g.capitalize() + "Group", [(n.split(".", 1)[1], Any) for n in SECTIONS
                                if n.startswith(g + ".")], frozen=True) for g in _GROUPS}


class Scene:
    """A validated scene. Read keys as attributes (`scene.load.levels`, a tuple); make
    variants with `replace`; `to_dict()` is the resolved nested dict the solvers read and
    results.json records. `file` and `overrides` are its provenance (what the command line
    records as scene_file and overrides)."""

    def __init__(self, resolved: dict, file: str = "", overrides: tuple[str, ...] = ()):
        """Use `load_scene`, `Scene.from_dict` or `replace`: `resolved` must come from
        `scene.resolve`."""
        self._resolved = copy.deepcopy(resolved)
        self.file = str(file)
        self.overrides = tuple(overrides)
        sections = {name: cls(**{k: _frozen(v) for k, v in self._resolved[name].items()})
                    for name, cls in SECTIONS.items()}
        for name, value in sections.items():
            if "." not in name:
                object.__setattr__(self, name, value)
        for group, cls in GROUPS.items():      # dotted sections: scene.mechanisms.plasticity
            object.__setattr__(self, group, cls(**{n.split(".", 1)[1]: v for n, v in
                                                   sections.items()
                                                   if n.startswith(group + ".")}))

    @classmethod
    def from_file(cls, path: str | Path, overrides=()) -> Scene:
        """A scene file with overrides: a dict {"load.alpha": 3} or "key=value" strings (TOML
        values, as `--set`). SceneError (one line naming the key or file) on bad input."""
        texts = _override_texts(overrides)
        return cls(schema.load(path, texts), str(path), texts)

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        """A scene from nested tables as a TOML file gives them ({"geometry": {"type":
        "straight"}, ...}; dotted sections nested or dotted), validated."""
        return cls(schema.resolve(copy.deepcopy(data)))

    def replace(self, **changes) -> Scene:
        """A validated variant: ``replace(**{"network.seed": 3, "load.levels": [0.2, 0.4]})``."""
        texts = _override_texts(changes)
        data = self.to_dict()
        for text in texts:
            key, value = schema.parse_override(text)
            section, _, name = key.rpartition(".")
            if section not in data:
                raise schema.SceneError(key, "an override key must be section.key; sections: "
                                        + ", ".join(schema.SCHEMA))
            data[section][name] = value
        return Scene(schema.resolve(data), self.file, self.overrides + texts)

    def for_seed(self, seed: int) -> Scene:
        """This scene with network.seed = `seed` and the same provenance (a study's seeds come
        from study.seeds, not from an override)."""
        return self._with_network(seed=int(seed))

    def with_network_file(self, path: str | Path) -> Scene:
        """This scene reading its network from `path` (a network file just written), the
        same provenance."""
        return self._with_network(file=str(path))

    def _with_network(self, **values) -> Scene:
        """This scene with these [network] values, set by the program itself (values of the
        resolved kinds), with the same provenance."""
        data = self.to_dict()
        data["network"].update(values)
        return Scene(data, self.file, self.overrides)

    def network_file(self, seed: int | None = None) -> str:
        """The network file with {seed} replaced (default network.seed); "" to generate."""
        return schema.network_file(self._resolved, seed)

    def identity(self) -> str:
        """The one definition of "the same run" (scene.run_identity)."""
        return schema.run_identity(self._resolved)

    def to_dict(self) -> dict:
        """The resolved scene (a copy): {section: {key: value}}, dotted sections by name."""
        return copy.deepcopy(self._resolved)

    def __eq__(self, other) -> bool:
        return isinstance(other, Scene) and self._resolved == other._resolved

    def __hash__(self):
        return hash(schema.fingerprint(self._resolved))

    def __repr__(self) -> str:
        return (f"Scene({self._resolved['scene']['name']!r}, geometry="
                f"{self._resolved['geometry']['type']!r}, file={self.file!r})")


def _override_texts(overrides) -> tuple[str, ...]:
    """Overrides as "key=value" strings: a dict's values written as TOML values."""
    if isinstance(overrides, dict):
        return tuple(f"{key}={_toml_value(value)}" for key, value in overrides.items())
    if isinstance(overrides, str):
        return (overrides,)
    return tuple(overrides)


def _toml_value(value) -> str:
    """A Python value as a TOML value (JSON's spelling is TOML's for these kinds)."""
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, (bool, int, float, str, list)):
        return json.dumps(value)
    raise schema.SceneError(str(value), "an override value must be a number, boolean, "
                            "string or list")


def as_dict(section) -> dict:
    """A section's keys and values as the resolved scene holds them (tuples as lists), for a
    JSON document."""
    def listed(value):
        return [listed(v) for v in value] if isinstance(value, tuple) else value
    return {f.name: listed(getattr(section, f.name)) for f in dataclasses.fields(section)}


def default_section(name: str, **changes):
    """Section [name] at the schema's defaults with `changes` applied, unvalidated: for
    assembling a model from its parts (a Scene is the validated way in)."""
    values = schema.defaults()[name] | changes
    return SECTIONS[name](**{k: _frozen(v) for k, v in values.items()})
