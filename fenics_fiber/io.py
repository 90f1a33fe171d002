"""Outputs: XDMF time series of the beam state and the results.json document."""
from __future__ import annotations

import json
import math
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl

from . import compat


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
        self.file.close()


def _clean(obj):
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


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


def write_json(path: Path, data: dict):
    """Write atomically: a crash never leaves a half-written results file."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=1))
    tmp.replace(path)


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
    from .network import Network
    doc = json.loads(Path(path).read_text())
    if doc.get("format") != NETWORK_FORMAT:
        raise ValueError(f"{path}: not a {NETWORK_FORMAT} file")
    return Network(np.array(doc["nodes"], dtype=float).reshape(-1, 2),
                   np.array(doc["segments"], dtype=np.int64).reshape(-1, 2),
                   attachment=np.array(doc["attachment"], dtype=np.int64),
                   domain_size=doc["domain_size"], center=tuple(doc["inclusion"]["center"]),
                   radius=doc["inclusion"]["radius"], report=doc.get("report", {}))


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


def save_array(path: Path, array: np.ndarray):
    """np.save, atomically: a killed run leaves the old file or the new one, never half."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npy")
    np.save(tmp, array)
    tmp.replace(path)


def save_arrays(path: Path, **arrays):
    """np.savez of named arrays, atomically (see save_array)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
