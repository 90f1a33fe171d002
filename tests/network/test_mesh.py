"""gmsh -> dolfinx round trip of a network: exact coordinates, connectivity, shared joints."""
import json
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from conftest import ROOT, SCENES

from fenics_fiber import compat, load_scene, network
from fenics_fiber.network.files import load_network, save_network
from fenics_fiber.network.mesh import ATTACHMENT_TAG, mesh_network


@pytest.fixture(scope="module")
def small():
    p = load_scene(SCENES / "paper.toml", ["network.domain_size=8", "network.seed=3"])
    return network.cut_inclusion(network.generate(p.network), 2.0, 0.05)


@pytest.mark.parametrize("eps,order", [(1, 2), (2, 2), (2, 1)])
def test_mesh_round_trip(small, eps, order):
    m = mesh_network(small, eps, order=order)
    mesh = m.fibers
    assert mesh.geometry.dim == 2 and mesh.topology.dim == 1
    X = compat.vertex_coordinates_by_vertex(mesh)
    n, s = len(small.nodes), len(small.segments)
    assert len(X) == n + s * (eps - 1)
    # every network node is exactly one mesh vertex (bitwise equal coordinates)
    index = {tuple(x): v for v, x in enumerate(X)}
    assert len(index) == len(X)
    node_vertex = np.array([index[tuple(x)] for x in small.nodes])
    # each segment: eps cells tagged k+1 forming a chain between its two end vertices
    mesh.topology.create_connectivity(1, 0)
    c2v = mesh.topology.connectivity(1, 0)
    tags = dict(zip(m.fiber_cells.indices, m.fiber_cells.values))
    by_segment = {}
    for c in range(mesh.topology.index_map(1).size_local):
        by_segment.setdefault(tags[c] - 1, []).extend(c2v.links(c).tolist())
    assert sorted(by_segment) == list(range(s))
    for k, (a, b) in enumerate(small.segments):
        count = Counter(by_segment[k])
        ends = {v for v, c in count.items() if c == 1}
        assert ends == {node_vertex[a], node_vertex[b]} and len(by_segment[k]) == 2 * eps
    # joints: a node of degree d is ONE vertex shared by d cells
    cells_at = Counter(v for c in range(c2v.num_nodes) for v in c2v.links(c))
    deg = small.degrees()
    assert all(cells_at[node_vertex[i]] == deg[i] for i in range(n))
    # attachment vertex tags
    tagged = set(m.fiber_vertices.indices[m.fiber_vertices.values == ATTACHMENT_TAG].tolist())
    assert tagged == set(node_vertex[small.attachment].tolist())
    # the inclusion triangulation: a disk of area pi R^2 whose boundary passes the attachments
    tri = m.inclusion
    assert tri.topology.dim == 2
    import dolfinx.fem
    import ufl
    area = dolfinx.fem.assemble_scalar(compat.form(1.0 * ufl.dx(domain=tri)))
    exact = np.pi * small.radius**2
    assert area == pytest.approx(exact, rel=1e-5 if order == 2 else 2e-2)   # h = R/4
    tx = tri.geometry.x[:, :2]
    for p in small.nodes[small.attachment]:
        assert np.min(np.hypot(*(tx - p).T)) < 1e-12


def test_network_file_round_trips(small, tmp_path):
    save_network(small, tmp_path / "n.geom.json")
    back = load_network(tmp_path / "n.geom.json")
    assert np.array_equal(back.nodes, small.nodes)
    assert np.array_equal(back.segments, small.segments)
    assert np.array_equal(back.attachment, small.attachment)
    assert back.radius == small.radius and back.domain_size == small.domain_size


def test_reference_network_in_meshes_loads_and_meshes():
    ref = load_network(ROOT / "meshes" / "reference-8Lf.geom.json")
    m = mesh_network(ref, 2, inclusion=False)
    assert m.fibers.topology.index_map(1).size_global == 2 * len(ref.segments)
    assert (ROOT / "meshes" / "reference-8Lf.msh").stat().st_size > 0


def test_network_command_outputs(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "network",
                        str(SCENES / "paper.toml"), "--set", "network.domain_size=10",
                        "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "network.json").read_text())
    for key in ("n_nodes", "n_segments", "mean_connectivity", "segment_length", "domain_size",
                "isotropy", "n_attachment_nodes", "n_crossings", "degree_histogram",
                "dropped_clusters", "density"):
        assert key in doc
    assert set(doc["segment_length"]) == {"mean", "std", "min", "max", "median", "p05",
                                          "fraction_below_0.2"}
    assert doc["triangles_per_node"] >= 0 and doc["interior_degree2_nodes"] >= 0
    for f in ("network.geom.json", "network.png", "network.msh"):
        assert (tmp_path / f).stat().st_size > 0
    back = load_network(tmp_path / "network.geom.json")
    assert len(back.segments) == doc["n_segments"]


def test_network_command_bad_input_is_one_line(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fenics_fiber.cli", "network",
                        str(SCENES / "paper.toml"), "--set", "network.density=0.8",
                        "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "network.density" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
