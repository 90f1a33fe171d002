"""The results document (results.json) and dotted-path lookup in documents read back."""
from __future__ import annotations

from fenics_fiber import compat
from fenics_fiber.version import __version__


def results_document(scene: dict, scene_file: str, overrides: list, result: dict,
                     wall: float) -> dict:
    """results.json: provenance (scene as resolved, versions) + a run's result."""
    doc = {"fenics_fiber": __version__, "scene_file": str(scene_file), "overrides": overrides,
           "scene": scene, "versions": {"fenics_fiber": __version__} | compat.versions()}
    doc.update(result)
    doc["timing"]["total"] = wall
    return doc


def lookup(doc, path: str):
    """doc['a']['b']['2.0'] for path 'a.b.2.0' (keys may contain dots: the region sizes);
    None where the path does not exist."""
    node, parts = doc, path.split(".")
    i = 0
    while i < len(parts):
        if not isinstance(node, dict):
            return None
        for j in range(len(parts), i, -1):          # the longest key that exists
            key = ".".join(parts[i:j])
            if key in node:
                node, i = node[key], j
                break
        else:
            return None
    return node
