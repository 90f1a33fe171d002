"""The inclusion cut: segments inside the disk removed, crossing ones cut and attached, clusters
without an attachment node dropped; and the network of a scene (generated or from a file)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import networkx as nx
import numpy as np

from fenics_fiber.network.files import load_network
from fenics_fiber.network.generate import generate
from fenics_fiber.network.graph import Network, NetworkError, compact_with_map
from fenics_fiber.network.lab import lab_network
from fenics_fiber.typed_scene import Scene


def scene_network(scene: Scene, warn=None) -> Network:
    """The network of a scene: generated, or network.file used exactly as the file says.

    A file with attachment nodes is already cut: it is used as it is, with its inclusion
    (whose diameter must be the scene's inclusion.diameter). A file without attachment nodes
    is uncut: the inclusion rules are applied to it around the file's inclusion centre.
    `warn(line)` hears about segments shorter than network.min_segment in a file."""
    p, inc = scene.network, scene.inclusion
    if not p.file:
        net = lab_network(p) if p.generator == "lab" else generate(p)
        return cut_inclusion(net, inc.diameter, p.min_segment, inc.centers,
                             inc.diameters or None)
    path = scene.network_file()
    net = load_network(path)
    _check_file_centers(net, inc.centers, path)
    want = np.array(inc.diameters or [inc.diameter] * len(net.inclusion_centers()))
    have = 2 * net.inclusion_radii()
    if have.shape != want.shape or (np.abs(have - want) > 1e-9 * want).any():
        key = "inclusion.diameters" if inc.diameters else "inclusion.diameter"
        what = (f"an inclusion of diameter {have[0]:g} L_f, the scene {want[0]:g}"
                if len(have) == 1 == len(want) else
                f"inclusions of diameters {have.tolist()} L_f, the scene {want.tolist()}")
        raise NetworkError(key, f"{path} has {what}; make them agree")
    short = np.flatnonzero(net.lengths() < p.min_segment) if len(net.segments) else []
    if len(short) and warn is not None:
        warn(f"WARNING: {path}: {len(short)} segment(s) shorter than network.min_segment "
             f"= {p.min_segment:g} L_f (first segments[{short[0]}], "
             f"{net.lengths()[short[0]]:.3g} L_f); they are kept and cost Newton iterations")
    if len(net.attachment):
        _check_as_given(net, path, clamped=p.boundary == "clamped")
        return replace(net, report=dict(net.report, cut_by="the file (its attachment nodes "
                                        "are used as given)"))
    try:
        return cut_inclusion(net, inc.diameter, p.min_segment, net.inclusion_centers(),
                             2 * have if net.radii else None)
    except NetworkError as err:                          # name the file it came from
        raise NetworkError(err.key, f"{path}: {err.reason}") from None


def _check_as_given(net: Network, path, clamped: bool):
    """A cut network file is solvable as it is: segments, no node outside them and (with a
    free outer boundary) no cluster without an attachment node, which would float free."""
    def bad(what):
        return NetworkError("network.file", f"{path}: {what}")
    if not len(net.segments):
        raise bad("has attachment nodes but no segment")
    lone = np.setdiff1d(np.arange(len(net.nodes)), net.segments.ravel())
    if len(lone):
        raise bad(f"{len(lone)} node(s) on no segment, first nodes[{lone[0]}]"
                  + (" (an attachment node)" if lone[0] in net.attachment else ""))
    if clamped:
        return
    _, dropped, _ = _attached_clusters(net.segments, net.attachment)
    if dropped:
        g = nx.Graph(net.segments.tolist())
        held = set(net.attachment.tolist())
        free = min(min(c) for c in nx.connected_components(g) if not c & held)
        raise bad(f"{dropped} cluster(s) without an attachment node would float free (first "
                  f"the one holding nodes[{free}]); cut it without attachment nodes to drop "
                  "them, or attach them")


def _check_file_centers(net: Network, centers: list, path):
    """A file's inclusion centres are used; a scene that sets others is refused."""
    if centers == [[0.0, 0.0]]:              # the default: the file's centres
        return
    have = net.inclusion_centers()
    if have.shape != (len(centers), 2) or not np.allclose(have, centers, atol=1e-9):
        raise NetworkError("inclusion.centers", f"{path} has inclusion centres "
                           f"{have.tolist()}, the scene {centers}; make them agree (or leave "
                           "inclusion.centers at its default to use the file's)")


def network_label(scene: Scene) -> str:
    """How outputs name a scene's network: its seed, or its file."""
    p = scene.network
    return (f"network file {Path(scene.network_file()).name}" if p.file
            else f"network seed {p.seed}")


def cut_inclusion(net: Network, diameter: float, min_segment: float,
                  centers=((0.0, 0.0),), diameters=None) -> Network:
    """Apply the inclusion rules around each inclusion and drop clusters attached to none.

    - a segment with both ends inside the disk is deleted;
    - a segment with exactly one end inside is cut where it meets the circle, and the cut
      point becomes an attachment node; cut points closer than min_segment along the circle
      merge into one; if the outside end is within min_segment of the circle, that end itself
      is moved radially onto the circle and becomes the attachment node (no short stub);
    - a segment with both ends outside stays, even if its chord crosses the disk, and is not
      attached;
    - every connected cluster without an attachment node is removed.
    The inclusions at `centers` (of this diameter, or of `diameters`) are cut one after the
    other, so a segment from one disk into another becomes a fiber joining their circles.
    """
    disks = np.array(centers, dtype=float)
    radii = 0.5 * np.array(diameters if diameters is not None else [diameter] * len(disks),
                           dtype=float)
    X, E = net.nodes, net.segments
    attach, counts = [], {k: 0 for k in ("removed_inside_segments", "cut_segments",
                                         "snapped_attachment_nodes", "passing_segments")}
    for c, R in zip(disks, radii):
        X, E, on_circle, done = _cut_disk(X, E, c, R, min_segment)
        if on_circle.size == 0:
            raise NetworkError("inclusion.diameter",
                               f"an inclusion of diameter {2 * R:g} L_f"
                               + (f" at {c.tolist()}" if len(disks) > 1 else "")
                               + " has no attachment points in this network (no segment "
                               "crosses its boundary)")
        attach.append(on_circle)
        counts = {key: counts[key] + done[key] for key in counts}
    attach = np.unique(np.concatenate(attach))
    E, dropped_clusters, dropped_segments = _attached_clusters(E, attach)
    if not len(E):
        raise NetworkError("inclusion.diameter", f"no segment of this network is left outside "
                           f"the inclusion{'s' if len(disks) > 1 else ''} of diameter "
                           f"{', '.join(f'{2 * R:g}' for R in radii)} L_f")
    is_attach = np.zeros(len(X), dtype=bool)
    is_attach[attach] = True
    X, E, remap = compact_with_map(X, E)
    report = dict(net.report) | counts | {
        "dropped_clusters": dropped_clusters,
        "dropped_cluster_segments": dropped_segments}
    return Network(X, E, attachment=_remapped(is_attach, remap), domain_size=net.domain_size,
                   center=tuple(disks[0]), radius=radii[0] if len(disks) > 1 else 0.5 * diameter,
                   report=report,
                   centers=tuple(map(tuple, disks.tolist())) if len(disks) > 1 else None,
                   radii=tuple(radii.tolist()) if diameters is not None and len(disks) > 1
                   else None)


def _cut_disk(nodes, segments, c, R, min_segment):
    """One disk's cut: (nodes with the cut points appended, the unique sorted segments left,
    the attachment nodes on this circle, the counts for the report)."""
    r = np.hypot(*(nodes - c).T)
    inside = r < R
    n_in = inside[segments].sum(axis=1)
    keep = segments[n_in == 0]
    crossing = segments[n_in == 1]
    X, cut, attach, snapped = _cut_crossing(nodes, crossing, inside, r, c, R, min_segment)
    E = np.unique(np.sort(np.vstack([keep, cut]), axis=1), axis=0)
    return X, E, attach, {"removed_inside_segments": int((n_in == 2).sum()),
                          "cut_segments": int(len(crossing)),
                          "snapped_attachment_nodes": snapped,
                          "passing_segments": int(_passing(nodes, keep, c, R))}


def _cut_crossing(nodes, crossing, inside, r, c, R, min_segment):
    """Cut (or snap) each segment with one end inside; returns (nodes with the cut points
    appended, the new outside pieces, sorted attachment nodes, number snapped)."""
    X = nodes.copy()
    out_end = np.where(inside[crossing[:, 0]], crossing[:, 1], crossing[:, 0])
    in_end = np.where(inside[crossing[:, 0]], crossing[:, 0], crossing[:, 1])
    new_nodes, new_segments, attach = [], [], set()
    cut_points = []                                 # (angle, node index)
    snapped = 0
    for o, i in zip(out_end, in_end):
        if r[o] - R < min_segment:                  # outside end hugs the circle: snap it,
            if int(o) not in attach:                 # once, however many of its segments
                X[o] = c + (X[o] - c) * (R / r[o])   # enter the disk
                attach.add(int(o))
                snapped += 1
            continue
        # intersection of the chord with the circle (the one between in_end and out_end)
        a, b = X[i] - c, X[o] - c
        d = b - a
        A, B, C = d @ d, 2 * a @ d, a @ a - R * R
        t = (-B + np.sqrt(B * B - 4 * A * C)) / (2 * A)
        p = c + a + t * d
        ang = np.arctan2(*(p - c)[::-1])
        near = [k for a0, k in cut_points if R * abs(np.angle(np.exp(1j * (a0 - ang)))) <
                min_segment]
        if near:
            k = near[0]
        else:
            k = len(X) + len(new_nodes)
            new_nodes.append(p)
            cut_points.append((ang, k))
            attach.add(k)
        new_segments.append((min(o, k), max(o, k)))
    X = np.vstack([X] + [np.array(new_nodes).reshape(-1, 2)])
    return (X, np.array(new_segments, dtype=np.int64).reshape(-1, 2),
            np.array(sorted(attach), dtype=np.int64), snapped)


def _attached_clusters(E, attach):
    """The segments of the clusters holding an attachment node, and what was dropped."""
    g = nx.Graph()
    g.add_edges_from(E.tolist())
    attached = set(attach.tolist())
    keep_nodes = set()
    dropped_clusters = dropped_segments = 0
    for comp in nx.connected_components(g):
        if comp & attached:
            keep_nodes |= comp
        else:
            dropped_clusters += 1
            dropped_segments += g.subgraph(comp).number_of_edges()
    mask = np.array([a in keep_nodes and b in keep_nodes for a, b in E], dtype=bool)
    return E[mask], dropped_clusters, dropped_segments


def _remapped(flags, remap):
    """Indices (in the compacted numbering) of the flagged old nodes that survived."""
    old = np.flatnonzero(flags & (remap >= 0))
    return np.sort(remap[old])


def _passing(X, E, c, R):
    """Segments with both ends outside whose chord crosses the disk."""
    a, b = X[E[:, 0]] - c, X[E[:, 1]] - c
    d = b - a
    t = np.clip(-np.einsum("ij,ij->i", a, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    closest = a + t[:, None] * d
    return np.count_nonzero(np.hypot(*closest.T) < R)

