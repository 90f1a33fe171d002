"""Network geometry files (network.geom.json): written at full precision, read back checked."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fenics_fiber.io.files import write_json
from fenics_fiber.io.inputs import read_input
from fenics_fiber.network.graph import Network, NetworkError

NETWORK_FORMAT = "fenics_fiber.network/1"
MESH_RESOLUTION = 1e-6    # shortest segment / domain_size that meshes (gmsh merges points)


def save_network(net, path: Path, scene: dict | None = None):
    """Network geometry as JSON (format NETWORK_FORMAT, lengths in L_f):
    {"format", "nodes": [[x, y], ...], "segments": [[i, j], ...] (0-based node indices),
     "attachment": [i, ...], "inclusion": {"center": [x, y], "radius": R, and with several
     inclusions "centers": [[x, y], ...] and "radii": [R, ...], the first being "center"
     and "radius"},
     "domain_size": S (square centred on the origin), "scene": the [network] table used}.
    Floats are written with repr precision, so load_network returns identical arrays."""
    write_json(path, {
        "format": NETWORK_FORMAT, "nodes": net.nodes.tolist(),
        "segments": net.segments.tolist(), "attachment": net.attachment.tolist(),
        "inclusion": {"center": list(net.center), "radius": net.radius}
        | ({"centers": [list(c) for c in net.centers], "radii": list(net.inclusion_radii())}
           if net.centers else {}),
        "domain_size": net.domain_size, "report": net.report, "scene": scene})


def load_network(path: Path):
    """A network.geom.json (format NETWORK_FORMAT), checked entry by entry: every defect is a
    NetworkError naming network.file, the count and the first offending entry."""
    def bad(what):
        return NetworkError("network.file", f"{path}: {what}")
    return read_input(path, lambda data: _parse(json.loads(data.decode("utf-8")), bad), bad,
                      "JSON file")


def _parse(doc, bad) -> Network:
    """The Network of a parsed network.geom.json document, checked."""
    if not isinstance(doc, dict) or doc.get("format") != NETWORK_FORMAT:
        raise bad(f"not a {NETWORK_FORMAT} file (a JSON object with \"format\": "
                  f"\"{NETWORK_FORMAT}\")")
    for key in ("nodes", "segments", "domain_size"):
        if key not in doc:
            raise bad(f"has no '{key}'")
    for key in ("report", "scene", "inclusion"):
        if doc.get(key) is not None and not isinstance(doc[key], dict):
            raise bad(f"'{key}' must be a JSON object")
    nodes = _table(doc["nodes"], float, "nodes", bad)
    segments = _table(doc["segments"], int, "segments", bad)
    attachment = doc.get("attachment", [])
    if not isinstance(attachment, list) or not all(_is_number(i) for i in attachment):
        raise bad("'attachment' must be a list of node indices")
    attachment = np.asarray(attachment).reshape(-1)
    n = len(nodes)
    if not np.isfinite(nodes).all():
        i = int(np.flatnonzero(~np.isfinite(nodes).all(axis=1))[0])
        raise bad(f"{int((~np.isfinite(nodes).all(axis=1)).sum())} node(s) with a non-finite "
                  f"coordinate, first nodes[{i}]")
    for name, idx in (("segments", segments.ravel()), ("attachment", attachment.ravel())):
        if idx.size and (idx.dtype.kind not in "iu" or idx.min() < 0 or idx.max() >= n):
            raise bad(f"{name} must hold node indices 0..{n - 1} (got {idx.tolist()[:3]}...)")
    loops = np.flatnonzero(segments[:, 0] == segments[:, 1]) if len(segments) else []
    if len(loops):
        raise bad(f"{len(loops)} self-loop segment(s), first segments[{loops[0]}]")
    size = doc["domain_size"]
    if not isinstance(size, (int, float)) or isinstance(size, bool) or not (0 < size <= 1e4):
        raise bad(f"domain_size must be a number in (0, 1e4] (got {size!r})")
    _check_geometry(nodes, segments, float(size), bad)
    inc = doc.get("inclusion") or {"center": [0.0, 0.0], "radius": 1.0}
    try:
        center = tuple(float(c) for c in inc["center"])
        radius = float(inc["radius"])
    except (KeyError, TypeError, ValueError):
        raise bad("inclusion must be {\"center\": [x, y], \"radius\": R}") from None
    if len(center) != 2 or not all(np.isfinite(center)) or not (np.isfinite(radius)
                                                                and radius > 0):
        raise bad(f"inclusion must have a finite centre [x, y] and radius > 0 (got {inc!r})")
    return Network(nodes, segments.astype(np.int64), attachment=attachment.astype(np.int64),
                   domain_size=float(size), center=center, radius=radius,
                   report=doc.get("report") or {}, centers=_centers(inc, center, bad),
                   radii=_radii(inc, radius, bad))


def _centers(inc: dict, center: tuple, bad) -> tuple | None:
    """The file's several inclusion centres (None: one inclusion), checked."""
    if "centers" not in inc:
        return None
    c = _table(inc["centers"], float, "inclusion.centers", bad)
    if len(c) < 2 or not np.isfinite(c).all() or tuple(c[0]) != center:
        raise bad("inclusion.centers must list two or more finite centres [x, y], the first "
                  "being inclusion.center")
    return tuple(tuple(float(v) for v in row) for row in c)


def _radii(inc: dict, radius: float, bad) -> tuple | None:
    """The file's inclusion radii (None: all `radius`), checked against its centres."""
    if "radii" not in inc:
        return None
    try:
        r = np.asarray(inc["radii"], dtype=float)
    except (TypeError, ValueError):
        r = np.zeros(0)
    if (r.ndim != 1 or len(r) != len(inc.get("centers", [])) or not np.isfinite(r).all()
            or (r <= 0).any() or r[0] != radius):
        raise bad("inclusion.radii must give one radius > 0 per centre, the first being "
                  "inclusion.radius")
    return tuple(float(v) for v in r)


def _check_geometry(nodes: np.ndarray, segments: np.ndarray, size: float, bad):
    """Nodes inside the domain, no two nodes at one point, no segment twice."""
    outside = np.flatnonzero(np.abs(nodes).max(axis=1) > 0.5 * size * (1 + 1e-9))
    if len(outside):
        raise bad(f"{len(outside)} node(s) outside the {size:g} L_f square domain_size "
                  f"says, first nodes[{outside[0]}] = {nodes[outside[0]].tolist()}")
    _, first, counts = np.unique(nodes, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        twice = np.flatnonzero(counts > 1)
        where = nodes[first[twice[0]]]
        same = np.flatnonzero((nodes == where).all(axis=1))
        raise bad(f"{int((counts[twice] - 1).sum())} duplicated node(s) (two nodes at one "
                  f"point), first nodes[{same[0]}] = nodes[{same[1]}] = {where.tolist()}")
    if len(segments):
        lengths = np.hypot(*(nodes[segments[:, 1]] - nodes[segments[:, 0]]).T)
        tiny = np.flatnonzero(lengths < MESH_RESOLUTION * size)
        if len(tiny):
            raise bad(f"{len(tiny)} segment(s) shorter than {MESH_RESOLUTION:g} of the domain "
                      f"(the mesher would merge their ends), first segments[{tiny[0]}] "
                      f"= {segments[tiny[0]].tolist()}, {lengths[tiny[0]]:.3g} L_f")
        pairs = np.sort(segments, axis=1)
        _, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
        if (counts > 1).any():
            i = first[np.flatnonzero(counts > 1)[0]]
            raise bad(f"{int((counts - 1).sum())} segment(s) listed twice, first "
                      f"segments[{i}] = {segments[i].tolist()}")


def _is_number(v) -> bool:
    """A JSON number (not a string that looks like one, not true/false)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _table(value, kind, name, bad) -> np.ndarray:
    """value as an (n, 2) array of kind, or bad(...) naming the entry."""
    rows = value if isinstance(value, list) else None
    if rows is None or not all(isinstance(r, list) and all(_is_number(v) for v in r)
                               for r in rows):
        first = next((i for i, r in enumerate(rows or [None]) if not (
            isinstance(r, list) and all(_is_number(v) for v in r))), 0)
        raise bad(f"'{name}' must be a list of pairs of numbers (first bad {name}[{first}])")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise bad(f"'{name}' must be a list of pairs of numbers") from None
    if arr.size == 0:
        return arr.reshape(0, 2).astype(kind)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise bad(f"'{name}' must be a list of pairs (2-D), got shape {list(arr.shape)}")
    if kind is int:
        frac = np.flatnonzero(np.isfinite(arr).all(axis=1) & (arr != np.round(arr)).any(axis=1))
        if len(frac) or not np.isfinite(arr).all():
            first = frac[0] if len(frac) else 0
            raise bad(f"'{name}' entries must be integers, first bad {name}[{first}]")
        return arr.astype(np.int64)
    return arr
