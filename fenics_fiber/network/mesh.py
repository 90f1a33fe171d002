"""gmsh model of a network with its inclusion, and its dolfinx meshes.

One gmsh model holds every segment as a straight curve split into `elements_per_segment`
second-order (3-node) line elements, and the inclusion disk triangulated with its boundary
through the attachment nodes (circle arcs between them). Physical groups of the .msh file:
  dim 1, tag 1        the fibers (curve k+1 is segment k)
  dim 0, tag 1        attachment nodes
  dim 2, tag 1        inclusion disk;   dim 1, tag 2   its boundary
dolfinx loads the fibers as a 1D mesh in 2D (gdim = 2) with cell tags (segment index + 1) and
vertex tags (1 = attachment), and the disk as a separate 2D mesh with boundary facet tags.
The cell and vertex tags are computed from coordinates after loading: gmshio's extraction is
quadratic in the number of physical groups (one group per segment took 580 s at 92 L_f) and
dolfinx 0.5.2's gmshio crashes on point groups.
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fenics_fiber import compat
from fenics_fiber.network.graph import Network

ATTACHMENT_TAG = 1
INCLUSION_TAG = 1
FIBER_GROUP = 1
BOUNDARY_GROUP = 2


@dataclass
class NetworkMeshes:
    """The dolfinx meshes of a network: fibers (with cell and vertex tags) and the inclusion
    disk."""
    fibers: object            # dolfinx 1D mesh in 2D
    fiber_cells: object       # cell tags: segment index + 1
    fiber_vertices: object    # vertex tags: ATTACHMENT_TAG at attachment nodes
    inclusion: object | None  # dolfinx 2D triangle mesh (None if not asked for)
    inclusion_facets: object | None


@contextmanager
def gmsh_session():
    """An initialised gmsh for the block (gmsh 4.8 on Debian 12 cannot say if it already is)."""
    import gmsh
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        yield gmsh
    finally:
        gmsh.finalize()


def _circle_points(net: Network, max_arc: float):
    """Boundary points of the disk: attachment nodes plus helpers so no arc exceeds max_arc."""
    d = net.nodes[net.attachment] - np.asarray(net.center)
    angles = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(angles)
    ang, att = angles[order], net.attachment[order]
    points = []          # (angle, node index or None)
    for k in range(len(att)):
        a0 = ang[k]
        a1 = ang[(k + 1) % len(att)] + (2 * math.pi if k == len(att) - 1 else 0.0)
        points.append((a0, int(att[k])))
        n_extra = int(math.ceil((a1 - a0) / max_arc)) - 1
        for j in range(1, n_extra + 1):
            points.append((a0 + (a1 - a0) * j / (n_extra + 1), None))
    return points


def build_model(gmsh, net: Network, elements_per_segment: int, fibers: bool = True,
                inclusion: bool = True, inclusion_size: float | None = None, order: int = 2,
                split=frozenset()):
    """Create and mesh a gmsh model (elements of `order`) with the fibers and/or inclusion.

    Point tags are node index + 1 in both parts, so a combined model shares the attachment
    points. split: nodes where each segment end gets a point of its own (the first segment
    in order keeps the node's), at the same position: joints that can rupture (fibers only).
    Returns (boundary arc tags, disk surface tag or None)."""
    gmsh.model.add("network")
    geo = gmsh.model.geo
    m = len(net.segments)
    if fibers:
        for i, (x, y) in enumerate(net.nodes):
            geo.addPoint(float(x), float(y), 0.0, tag=i + 1)
        taken, tag = set(), len(net.nodes) + 2
        for k, ends in enumerate(net.segments):
            points = []
            for n in map(int, ends):
                if n in split and n in taken:
                    x, y = net.nodes[n]
                    points.append(geo.addPoint(float(x), float(y), 0.0, tag=tag))
                    tag += 1
                else:
                    points.append(n + 1)
                    taken.add(n)
            geo.addLine(*points, tag=k + 1)
    arcs, surface = [], None
    if inclusion:
        h = inclusion_size or net.radius / 4
        cx, cy = net.center
        centre = geo.addPoint(cx, cy, 0.0, h, tag=len(net.nodes) + 1)
        tags = []
        for ang, node in _circle_points(net, math.pi / 2):
            if node is None:
                tags.append(geo.addPoint(cx + net.radius * math.cos(ang),
                                         cy + net.radius * math.sin(ang), 0.0, h))
            else:
                if not fibers:
                    geo.addPoint(*net.nodes[node], 0.0, h, tag=node + 1)
                tags.append(node + 1)
        for p, q in zip(tags, tags[1:] + tags[:1]):
            arcs.append(geo.addCircleArc(p, centre, q, tag=m + 1 + len(arcs)))
        surface = geo.addPlaneSurface([geo.addCurveLoop(arcs)])
    geo.synchronize()
    if inclusion:   # the arcs' centre becomes a triangle vertex: no node left outside a cell
        gmsh.model.mesh.embed(0, [len(net.nodes) + 1], 2, surface)
    if fibers:
        for k in range(m):
            gmsh.model.mesh.setTransfiniteCurve(k + 1, elements_per_segment + 1)
    if inclusion:
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", inclusion_size or net.radius / 4)
    gmsh.model.mesh.generate(2 if inclusion else 1)
    gmsh.model.mesh.setOrder(order)
    return arcs, surface


def _set_groups(gmsh, net: Network, arcs, surface):
    """The physical groups of the module doc, for whichever parts the model holds."""
    m = len(net.segments)
    if gmsh.model.getEntities(1) and gmsh.model.getEntities(1)[0][1] <= m:
        gmsh.model.addPhysicalGroup(1, list(range(1, m + 1)), tag=FIBER_GROUP)
        gmsh.model.addPhysicalGroup(0, [int(a) + 1 for a in net.attachment], tag=ATTACHMENT_TAG)
    if surface is not None:
        gmsh.model.addPhysicalGroup(2, [surface], tag=INCLUSION_TAG)
        gmsh.model.addPhysicalGroup(1, arcs, tag=BOUNDARY_GROUP)


def _segment_tags(mesh, net: Network):
    """Cell tags = index + 1 of the segment each cell lies on (its midpoint is on the segment;
    another segment can only pass through it at an isolated crossing point)."""
    import dolfinx.mesh
    from scipy.spatial import cKDTree
    g = compat.geometry_dofmap(mesh)
    n_cells = mesh.topology.index_map(1).size_local
    x = mesh.geometry.x[:, :2]
    mid = 0.5 * (x[g[:n_cells, 0]] + x[g[:n_cells, 1]])
    a, b = net.nodes[net.segments[:, 0]], net.nodes[net.segments[:, 1]]
    seg_mid, half = 0.5 * (a + b), 0.5 * np.hypot(*(b - a).T)
    tree = cKDTree(seg_mid)
    values = np.empty(n_cells, dtype=np.int32)
    for c, cand in enumerate(tree.query_ball_point(mid, half.max() * (1 + 1e-9))):
        cand = np.asarray(cand)
        d = b[cand] - a[cand]
        t = np.einsum("ij,ij->i", mid[c] - a[cand], d) / np.einsum("ij,ij->i", d, d)
        off = mid[c] - (a[cand] + np.clip(t, 0, 1)[:, None] * d)
        values[c] = cand[np.argmin(np.einsum("ij,ij->i", off, off))] + 1
    return dolfinx.mesh.meshtags(mesh, 1, np.arange(n_cells, dtype=np.int32), values)


def _attachment_tags(mesh, net: Network):
    """Vertex tags (ATTACHMENT_TAG) at the mesh vertices that coincide with attachment nodes."""
    import dolfinx.mesh
    from scipy.spatial import cKDTree
    vertex_x = compat.vertex_coordinates_by_vertex(mesh)
    dist, idx = cKDTree(vertex_x).query(net.nodes[net.attachment])
    local = np.sort(idx[dist < 1e-12 * max(1.0, net.domain_size)]).astype(np.int32)
    return dolfinx.mesh.meshtags(mesh, 0, local, np.full(len(local), ATTACHMENT_TAG,
                                                         dtype=np.int32))


def write_msh(net: Network, path: Path, elements_per_segment: int = 2):
    """The whole model (fibers, attachment points, inclusion) as one gmsh .msh file."""
    with gmsh_session() as gmsh:
        arcs, surface = build_model(gmsh, net, elements_per_segment)
        _set_groups(gmsh, net, arcs, surface)
        gmsh.write(str(path))


def mesh_network(net: Network, elements_per_segment: int = 2, comm=None,
                 inclusion: bool = True, order: int = 2, split=frozenset()) -> NetworkMeshes:
    """gmsh -> dolfinx: the fiber line mesh and, if asked for, the inclusion triangles.

    split: joints whose segment ends get mesh vertices of their own (build_model).
    order: geometry order of the dolfinx meshes. Segments are straight, so order 1 loses
    nothing for the fibers (the solver uses it: XDMF then stores P1 fields on a P1 mesh on
    both dolfinx versions); the unknowns are P2 whatever the geometry order.

    The two parts are meshed as separate gmsh models: dolfinx 0.5.2's gmshio crashes on a
    model with nodes outside the extracted physical groups.
    """
    from mpi4py import MPI
    comm = comm or MPI.COMM_WORLD
    gmshio = compat.gmshio()
    with gmsh_session() as gmsh:
        build_model(gmsh, net, elements_per_segment, inclusion=False, order=order,
                    split=split)
        gmsh.model.addPhysicalGroup(1, list(range(1, len(net.segments) + 1)), tag=FIBER_GROUP)
        fibers = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=2)[0]
        gmsh.model.remove()
        tri = tri_facets = None
        if inclusion:
            arcs, surface = build_model(gmsh, net, elements_per_segment, fibers=False,
                                        order=order)
            _set_groups(gmsh, net, arcs, surface)
            tri, _, tri_facets = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=2)[:3]
            gmsh.model.remove()
    return NetworkMeshes(fibers, _segment_tags(fibers, net), _attachment_tags(fibers, net),
                         tri, tri_facets)
