"""Networks made elsewhere, converted to ours: the Notbohm lab's MATLAB/Octave output (.mat) and
Abaqus input files (.inp). Each conversion is stated in its docstring and recorded in the
network's report.
"""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.inputs import read_input
from fenics_fiber.network.convert import to_network
from fenics_fiber.network.graph import Network, NetworkError

BEAM_TYPES = ("B21", "B22", "B31", "B32")      # 2-node and 3-node beams: one segment each
ATTACHMENT_SET = "CONNECT"                     # the .inp node set tied to the inclusion


class ImportFailed(FenicsFiberError, RuntimeError):
    """A foreign network file that cannot be converted; str() is one line naming it."""


def _bad(path, what) -> ImportFailed:
    return ImportFailed(f"--from {path}: {what}")


def read_mat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """`nodes` (N x 2, or N x 3 with z dropped) and `fibers` (M x 2, 1-based) of a MATLAB
    file: v5/v7 through scipy.io, v7.3 (HDF5) through h5py (whose arrays are transposed)."""
    return read_input(path, lambda data: _parse_mat(path, data), lambda why: _bad(path, why),
                      "MATLAB file")


def _parse_mat(path, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    import scipy.io
    try:
        d = scipy.io.loadmat(io.BytesIO(data))
    except NotImplementedError:                  # v7.3: HDF5
        import h5py
        with h5py.File(io.BytesIO(data), "r") as f:
            d = {k: np.asarray(f[k]).T for k in ("nodes", "fibers") if k in f}
    for key in ("nodes", "fibers"):
        if key not in d:
            raise _bad(path, f"has no variable '{key}'")
    try:
        nodes, fibers = np.asarray(d["nodes"], float), np.asarray(d["fibers"], float)
    except (TypeError, ValueError):
        raise _bad(path, "nodes and fibers must be numeric arrays") from None
    if nodes.ndim != 2 or nodes.shape[1] not in (2, 3) or fibers.ndim != 2 or \
            fibers.shape[1] != 2:
        raise _bad(path, f"nodes must be N x 2 or N x 3 and fibers M x 2 (got "
                   f"{list(nodes.shape)} and {list(fibers.shape)})")
    if not np.isfinite(nodes).all() or not np.isfinite(fibers).all() or len(fibers) == 0 or \
            (fibers != np.round(fibers)).any() or fibers.min() < 1 or \
            fibers.max() > len(nodes):
        raise _bad(path, f"fibers must be 1-based node indices 1..{len(nodes)} (at least "
                   "one) and nodes finite")
    return nodes[:, :2], fibers.astype(np.int64) - 1


def from_mat(path: Path, domain_size: float) -> Network:
    """The lab generator's output as an uncut network in L_f (fenics_fiber.network.convert:
    self-loops and repeated fibers dropped, scaled so the kept segments have mean length 1,
    cropped to the domain_size square, unused nodes dropped)."""
    nodes, fibers = read_mat(path)
    try:
        return to_network(nodes, fibers, domain_size, {"source": Path(path).name})
    except NetworkError as err:
        raise _bad(path, err.reason) from None


def read_inp(path: Path) -> tuple[dict, list, list]:
    """({node id: (x, y)}, [(id_a, id_b)] of the beam elements (end nodes of 3-node ones),
    [attachment node ids] of the CONNECT set) of an Abaqus input file."""
    return read_input(path, lambda data: _parse_inp(path, data.decode("utf-8")),
                      lambda why: _bad(path, why), "Abaqus input (text) file")


def _parse_inp(path, text: str) -> tuple[dict, list, list]:
    nodes, elements, attach, block = {}, [], [], None
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("**"):
            continue
        if line.startswith("*"):
            block = _keyword(line)
            continue
        fields = [f for f in re.split(r"[,\s]+", line) if f]
        try:
            if block == "node":
                xy = (float(fields[1]), float(fields[2]))
                if not np.isfinite(xy).all():
                    raise ValueError
                nodes[int(fields[0])] = xy
            elif block == "beam":
                elements.append((int(fields[1]), int(fields[-1])))
            elif block == "attach":
                attach += [int(f) for f in fields]
        except (ValueError, IndexError):
            raise _bad(path, f"line {number} cannot be read: {raw.strip()[:60]!r}") from None
    return nodes, elements, attach


def _keyword(line: str) -> str | None:
    """Which data block an Abaqus keyword line opens (None: one we skip)."""
    parts = line.upper().replace(" ", "").split(",")
    params = dict(p.split("=", 1) for p in parts[1:] if "=" in p)
    if parts[0] == "*NODE":
        return "node"
    if parts[0] == "*ELEMENT" and params.get("TYPE") in BEAM_TYPES:
        return "beam"
    if parts[0] == "*NSET" and params.get("NSET") == ATTACHMENT_SET and \
            "GENERATE" not in parts:
        return "attach"
    return None


def from_inp(path: Path, domain_size: float, diameter: float) -> Network:
    """An Abaqus input as a cut network, lengths taken as L_f (no rescaling): nodes of the
    beam elements in the order of their ids, one segment per beam element (a 3-node element
    joins its end nodes), self-loops and repeated elements dropped, the CONNECT node set as
    the attachment nodes, the inclusion at the origin with the scene's diameter."""
    nodes, elements, attach = read_inp(path)
    if not elements:
        raise _bad(path, "has no beam elements (*ELEMENT, TYPE= one of "
                   f"{', '.join(BEAM_TYPES)})")
    missing = sorted({i for e in elements for i in e} - set(nodes))
    if missing:
        raise _bad(path, f"{len(missing)} element node(s) without a *NODE entry, "
                   f"first {missing[0]}")
    beams = [e for e in elements if e[0] != e[1]]
    if not beams:
        raise _bad(path, "every beam element joins a node to itself")
    _, first = np.unique(np.sort(np.array(beams), axis=1), axis=0, return_index=True)
    pairs = [beams[i] for i in sorted(first)]
    ids = sorted({i for e in pairs for i in e})
    index = {node: k for k, node in enumerate(ids)}
    if not attach:
        raise _bad(path, f"has no node set {ATTACHMENT_SET} (the attachment nodes)")
    lost = [a for a in attach if a not in index]
    if lost:
        raise _bad(path, f"{len(lost)} {ATTACHMENT_SET} node(s) on no beam element, "
                   f"first {lost[0]}")
    return Network(np.array([nodes[i] for i in ids]),
                   np.array([(index[a], index[b]) for a, b in pairs], dtype=np.int64),
                   attachment=np.array(sorted(index[a] for a in attach), dtype=np.int64),
                   domain_size=domain_size, center=(0.0, 0.0), radius=0.5 * diameter,
                   report={"source": Path(path).name,
                           "self_loops_dropped": len(elements) - len(beams),
                           "duplicate_elements_dropped": len(beams) - len(pairs)})


def import_network(path: Path, scene) -> Network:
    """A foreign network file by its suffix (.mat or .inp), for the scene's domain and
    inclusion."""
    path = Path(path)
    if not path.is_file():
        raise _bad(path, "no such file")
    size, diameter = scene.network.domain_size, scene.inclusion.diameter
    if path.suffix.lower() == ".mat":
        return from_mat(path, size)
    if path.suffix.lower() == ".inp":
        return from_inp(path, size, diameter)
    raise _bad(path, "give a MATLAB/Octave .mat (nodes, fibers) or an Abaqus .inp file")
