"""Outputs: XDMF time series of the beam state and the results.json document."""
from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl

from . import compat
from .files import write_json

FULL_DISK_BYTES = 1 << 20     # less free space than this after a failed write: the disk is full


class BeamXDMF:
    """u (P1 vector), theta (P1) and axial force EA*eps (DG0) per accepted state.

    u and theta are interpolated to the mesh vertices (P1: XDMF stores vertex data). The axial
    force is the cell average with the beam's own 2-point Gauss rule: with reduced integration
    the strains are accurate only at the Gauss (Barlow) points, and the cell midpoint carries a
    spurious zero-energy oscillation (1e3 x the true force in a slender cantilever). The
    'time' of each step is the load parameter lam.
    """

    def __init__(self, path: Path, mesh, forms, cell_fields: dict | None = None):
        """cell_fields: name -> callable returning one value per local cell (DG0 output)."""
        self.mesh = mesh
        self.path = Path(path)
        self.file = compat.xdmf_file(mesh.comm, path, "w")
        self.file.write_mesh(mesh)
        self.u = dolfinx.fem.Function(compat.function_space(mesh, "Lagrange", 1, (2,)), name="u")
        self.theta = dolfinx.fem.Function(compat.function_space(mesh, "Lagrange", 1), name="theta")
        V0 = compat.function_space(mesh, "DG", 0)
        self.N = dolfinx.fem.Function(V0, name="axial_force")
        w = forms.w
        self._u_expr = ufl.as_vector([w[0], w[1]])
        self._theta_expr = w[2]
        v0 = ufl.TestFunction(V0)
        self._N_form = compat.form(forms.axial_force * v0 * forms.dx)
        self._length = dolfinx.fem.petsc.assemble_vector(compat.form(v0 * forms.dx)).array.copy()
        self._cell_dof = compat.dg0_cell_dofs(V0)
        self._extra = {name: (dolfinx.fem.Function(V0, name=name), fn)
                       for name, fn in (cell_fields or {}).items()}

    def write(self, t: float):
        """Append the current state at time t; a failed HDF5 write is an OSError naming the
        file (ENOSPC when the disk is full)."""
        try:
            self._write(t)
        except RuntimeError as err:
            raise _write_error(self.path, err) from None

    def _write(self, t: float):
        compat.interpolate_expression(self.u, self._u_expr)
        compat.interpolate_expression(self.theta, self._theta_expr)
        integral = dolfinx.fem.petsc.assemble_vector(self._N_form)
        self.N.x.array[:len(self._length)] = integral.array / self._length
        integral.destroy()
        for f, fn in self._extra.values():
            f.x.array[self._cell_dof] = fn()
        for f in (self.u, self.theta, self.N, *(f for f, _ in self._extra.values())):
            self.file.write_function(f, t)

    def close(self):
        try:
            self.file.close()
        except RuntimeError as err:
            raise _write_error(self.path, err) from None


def _write_error(path: Path, err: RuntimeError) -> OSError:
    h5 = Path(path).with_suffix(".h5")
    full = shutil.disk_usage(h5.parent).free < FULL_DISK_BYTES
    return OSError(errno.ENOSPC if full else errno.EIO,
                   os.strerror(errno.ENOSPC) if full else f"HDF5 write failed ({err})", str(h5))


def silence_hdf5_errors():
    """Stop the HDF5 C library (the one dolfinx loaded) from printing its error stack to
    stderr: a failed write reaches the user as one line (BeamXDMF.write), not ~20 lines of
    diagnostics."""
    with open("/proc/self/maps") as maps:
        libs = {line.split()[-1] for line in maps if "libhdf5" in line and ".so" in line
                and "_hl" not in line}
    for lib in libs:
        try:
            ctypes.CDLL(lib).H5Eset_auto2(ctypes.c_int64(0), None, None)   # H5E_DEFAULT
        except (OSError, AttributeError):
            pass


def results_document(scene: dict, scene_file: str, overrides: list, result: dict,
                     wall: float) -> dict:
    """results.json: provenance (scene as resolved, versions) + a run's result."""
    from . import __version__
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


NETWORK_FORMAT = "fenics_fiber.network/1"


def save_network(net, path: Path, scene: dict | None = None):
    """Network geometry as JSON (format NETWORK_FORMAT, lengths in L_f):
    {"format", "nodes": [[x, y], ...], "segments": [[i, j], ...] (0-based node indices),
     "attachment": [i, ...], "inclusion": {"center": [x, y], "radius": R},
     "domain_size": S (square centred on the origin), "scene": the [network] table used}.
    Floats are written with repr precision, so load_network returns identical arrays."""
    write_json(path, {
        "format": NETWORK_FORMAT, "nodes": net.nodes.tolist(),
        "segments": net.segments.tolist(), "attachment": net.attachment.tolist(),
        "inclusion": {"center": list(net.center), "radius": net.radius},
        "domain_size": net.domain_size, "report": net.report, "scene": scene})


def load_network(path: Path):
    """A network.geom.json (format NETWORK_FORMAT), checked entry by entry: every defect is a
    NetworkError naming network.file, the count and the first offending entry."""
    from .network import Network, NetworkError

    def bad(what):
        return NetworkError("network.file", f"{path}: {what}")
    try:
        doc = json.loads(Path(path).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise bad(f"not a readable JSON file ({err.__class__.__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != NETWORK_FORMAT:
        raise bad(f"not a {NETWORK_FORMAT} file (a JSON object with \"format\": "
                  f"\"{NETWORK_FORMAT}\")")
    for key in ("nodes", "segments", "domain_size"):
        if key not in doc:
            raise bad(f"has no '{key}'")
    nodes = _table(doc["nodes"], float, "nodes", bad)
    segments = _table(doc["segments"], int, "segments", bad)
    attachment = np.asarray(doc.get("attachment", []))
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
    if not isinstance(size, (int, float)) or not (0 < size <= 1e4):
        raise bad(f"domain_size must be a number in (0, 1e4] (got {size!r})")
    inc = doc.get("inclusion") or {"center": [0.0, 0.0], "radius": 1.0}
    try:
        center = tuple(float(c) for c in inc["center"])
        radius = float(inc["radius"])
    except (KeyError, TypeError, ValueError):
        raise bad("inclusion must be {\"center\": [x, y], \"radius\": R}") from None
    return Network(nodes, segments.astype(np.int64), attachment=attachment.astype(np.int64),
                   domain_size=float(size), center=center, radius=radius,
                   report=doc.get("report", {}))


def _table(value, kind, name, bad) -> np.ndarray:
    """value as an (n, 2) array of kind, or bad(...) naming the entry."""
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
            raise bad(f"'{name}' entries must be integers, first bad {name}[{frac[0] if len(frac) else 0}]")
        return arr.astype(np.int64)
    return arr


def read_xdmf(path: Path) -> dict:
    """The mesh and every time series of a dolfinx XDMF file, read with h5py (no dolfinx):
    {"x": (n, 2), "cells": (m, k), "series": {name: [(time, array), ...]}}."""
    import xml.etree.ElementTree as ET
    import h5py
    path = Path(path)
    root = ET.parse(path).getroot()
    out = {"series": {}}
    with h5py.File(path.with_suffix(".h5")) as h5:
        out["x"] = h5["/Mesh/mesh/geometry"][:, :2]
        out["cells"] = h5["/Mesh/mesh/topology"][:]
        for grid in root.iter("Grid"):
            if grid.get("GridType") != "Collection":
                continue
            items = []
            for step in grid.findall("Grid"):
                t = float(step.find("Time").get("Value"))
                item = step.find("Attribute").find("DataItem").text.split(":")[1]
                items.append((t, h5[item][:]))
            out["series"][grid.get("Name")] = items
    return out
