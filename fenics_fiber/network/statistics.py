"""Statistics of a network (network.json): counts, lengths, connectivity, isotropy, crossings."""
from __future__ import annotations

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from fenics_fiber.network.graph import Network


def statistics_connectivity(net: Network) -> float:
    """Mean number of segments at cross-link nodes (degree >= 3)."""
    deg = net.degrees()
    return float(deg[deg >= 3].mean()) if (deg >= 3).any() else 0.0


def crossings(X, E) -> int:
    """Pairs of segments that cross in the plane without sharing a node."""
    mid = 0.5 * (X[E[:, 0]] + X[E[:, 1]])
    half = 0.5 * np.hypot(*(X[E[:, 1]] - X[E[:, 0]]).T)
    pairs = cKDTree(mid).query_pairs(2 * half.max(), output_type="ndarray")
    if len(pairs) == 0:
        return 0
    i, j = pairs[:, 0], pairs[:, 1]
    share = (E[i, 0] == E[j, 0]) | (E[i, 0] == E[j, 1]) | (E[i, 1] == E[j, 0]) | \
        (E[i, 1] == E[j, 1])
    i, j = i[~share], j[~share]
    p1, p2, q1, q2 = X[E[i, 0]], X[E[i, 1]], X[E[j, 0]], X[E[j, 1]]

    def orient(a, b, c):
        return np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                       - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    cross = (orient(p1, p2, q1) * orient(p1, p2, q2) < 0) & \
            (orient(q1, q2, p1) * orient(q1, q2, p2) < 0)
    return int(cross.sum())


def count_triangles(segments) -> int:
    """The number of 3-cycles of the simple graph of (m, 2) node pairs (repeats and
    self-loops do not count)."""
    segments = np.asarray(segments)
    g = nx.Graph()
    g.add_edges_from(segments[segments[:, 0] != segments[:, 1]].tolist())
    return sum(nx.triangles(g).values()) // 3


def triangles(net: Network) -> int:
    """The number of 3-cycles (triangles of segments)."""
    return count_triangles(net.segments)


def statistics(net: Network) -> dict:
    """network.json statistics; lengths in L_f, density in nodes per L_f^2."""
    lengths = net.lengths()
    deg = net.degrees()
    d = net.nodes[net.segments[:, 1]] - net.nodes[net.segments[:, 0]]
    phi = np.arctan2(d[:, 1], d[:, 0])
    area = net.domain_size**2 - (np.pi * net.radius**2 if not net.centers
                                 else float(np.pi * (net.inclusion_radii() ** 2).sum()))
    return {
        "n_nodes": int(len(net.nodes)),
        "n_segments": int(len(net.segments)),
        "mean_connectivity": statistics_connectivity(net),
        "connectivity_definition": "mean number of segments at cross-link nodes (degree >= 3)",
        "mean_degree_all_nodes": float(deg.mean()),
        "degree_histogram": {str(k): int(v) for k, v in enumerate(np.bincount(deg)) if v},
        "segment_length": {"mean": float(lengths.mean()), "std": float(lengths.std()),
                           "min": float(lengths.min()), "max": float(lengths.max()),
                           "median": float(np.median(lengths)),
                           "p05": float(np.percentile(lengths, 5)),
                           "fraction_below_0.2": float((lengths < 0.2).mean())},
        "triangles_per_node": triangles(net) / len(net.nodes),
        "interior_degree2_nodes": int(((deg == 2) & (np.abs(net.nodes - net.center).max(axis=1)
                                                     < 0.5 * net.domain_size - 1.0)).sum()),
        "total_length": float(lengths.sum()),
        "domain_size": float(net.domain_size),
        "density": {"nodes_per_area": float(len(net.nodes) / area),
                    "length_per_area": float(lengths.sum() / area)},
        "isotropy": float(np.mean(np.cos(2 * phi))),
        "isotropy_sin": float(np.mean(np.sin(2 * phi))),
        "n_crossings": crossings(net.nodes, net.segments),
        "n_attachment_nodes": int(len(net.attachment)),
        "inclusion": {"center": list(net.center), "diameter": 2 * net.radius}
        | ({"centers": net.inclusion_centers().tolist(),
            "diameters": (2 * net.inclusion_radii()).tolist()} if net.centers else {}),
        "duplicate_nodes": int(len(net.nodes) - len(np.unique(net.nodes, axis=0))),
        **net.report,
    }

