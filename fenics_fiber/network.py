"""Quasi-2D Lindström-type random fiber networks: generation, inclusion cut, statistics.

Units: lengths in L_f (the target mean segment length). The square domain is centred on the
origin; the inclusion is a disk of diameter D at the centre. A "segment" (the paper's fiber)
joins two cross-link nodes; segments that cross in the plane are not connected (quasi-2D).

Generation (seeded, vectorised numpy/scipy):
1. nodes uniform in a square larger than the domain by the crop fraction on each side;
   target valencies drawn from the valency distribution;
2. linking: in random order each node joins random candidates among its nearest not-full
   neighbours (KD-tree, at most `candidates` looked at); under-connected nodes are topped up
   to three links from their nearest neighbours whatever their fill;
3. simulated annealing of sum (l - L_f)^2 by Metropolis moves of whole independent sets of
   nodes (a graph colouring: no two moved nodes share a segment, so local energy changes are
   exact), with end-point swaps between the worst segments, then branch straightening (each
   node moves toward the line through its most collinear pair of neighbours) and a greedy
   re-anneal;
4. an isotropic rescale makes the mean segment length exactly L_f (annealing approaches it
   slowly; the realised density is reported);
5. merge rule: a segment shorter than `min_segment` is contracted (its ends merge at its
   midpoint); then the domain is cropped (segments with an end outside are dropped).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree


class NetworkError(ValueError):
    """Impossible network parameters; str() names the parameter."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.reason = message
        super().__init__(f"scene key '{key}': {message}")


@dataclass
class Network:
    nodes: np.ndarray                  # (n, 2) reference coordinates, L_f
    segments: np.ndarray               # (m, 2) node indices
    attachment: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    domain_size: float = 23.0
    center: tuple = (0.0, 0.0)
    radius: float = 1.0                # inclusion radius
    report: dict = field(default_factory=dict)   # what generation / cut / pruning did

    def lengths(self) -> np.ndarray:
        d = self.nodes[self.segments[:, 1]] - self.nodes[self.segments[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    def degrees(self) -> np.ndarray:
        return np.bincount(self.segments.ravel(), minlength=len(self.nodes))


# -- generation --------------------------------------------------------------------------

def _link(X, targets, candidates, rng):
    n = len(X)
    k = min(candidates + 1, n)
    _, near = cKDTree(X).query(X, k=k)
    degree = np.zeros(n, dtype=np.int64)
    links: set[tuple[int, int]] = set()
    for i in rng.permutation(n):
        need = targets[i] - degree[i]
        if need <= 0:
            continue
        cand = [j for j in near[i, 1:] if degree[j] < targets[j]
                and (min(i, j), max(i, j)) not in links]
        # random choice among the nearest few free candidates
        pool = cand[:need + 2]
        for j in rng.permutation(pool)[:need]:
            links.add((min(i, j), max(i, j)))
            degree[i] += 1
            degree[j] += 1
    for i in np.flatnonzero(degree < 3):                 # top up, ignoring the others' fill
        for j in near[i, 1:]:
            if degree[i] >= 3:
                break
            e = (min(i, j), max(i, j))
            if e not in links:
                links.add(e)
                degree[i] += 1
                degree[j] += 1
    return np.array(sorted(links), dtype=np.int64)


def _adjacency(n, E):
    """CSR adjacency: for node i, neighbours nbr[ptr[i]:ptr[i+1]]."""
    both = np.concatenate([E, E[:, ::-1]])
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(both[:, 0], minlength=n), out=ptr[1:])
    return ptr, both[:, 1]


def _colour_classes(n, E):
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(E.tolist())
    colour = nx.greedy_color(g, strategy="largest_first")
    col = np.array([colour[i] for i in range(n)])
    return [np.flatnonzero(col == c) for c in range(col.max() + 1)]


def _gather(ptr, nbr, nodes):
    return [nbr[ptr[a]:ptr[a + 1]] for a in nodes]


def _anneal(X, E, L, sweeps, T0, step0, box, rng, classes):
    ptr, nbr = _adjacency(len(X), E)
    # neighbour lists per colour class, concatenated once
    prepared = []
    for cls in classes:
        counts = ptr[cls + 1] - ptr[cls]
        owner = np.repeat(np.arange(len(cls)), counts)
        idx = np.concatenate(_gather(ptr, nbr, cls)) if len(cls) else np.zeros(0, np.int64)
        prepared.append((cls, owner, idx))
    for s in range(sweeps):
        frac = 1.0 - s / max(sweeps - 1, 1)
        T = T0 * frac**2
        step = step0 * (0.1 + 0.9 * frac)
        for cls, owner, idx in prepared:
            if not len(cls):
                continue
            trial = X[cls] + rng.normal(scale=step, size=(len(cls), 2))
            np.clip(trial, -box, box, out=trial)

            def energy(pos):
                d = X[idx] - pos[owner]
                return np.bincount(owner, weights=(np.hypot(d[:, 0], d[:, 1]) - L) ** 2,
                                   minlength=len(cls))
            dE = energy(trial) - energy(X[cls])
            accept = dE < 0
            if T > 0:
                accept |= rng.random(len(cls)) < np.exp(-np.maximum(dE, 0) / T)
            X[cls[accept]] = trial[accept]
    return X


def _swap_endpoints(X, E, L, rng, rounds=20, worst=0.05):
    """Swap ends between pairs of the worst segments when it lowers sum (l-L)^2."""
    links = {tuple(e) for e in E.tolist()}
    E = E.copy()
    swaps = 0

    def cost(a, b):
        return (np.hypot(*(X[a] - X[b])) - L) ** 2

    for _ in range(rounds):
        lengths = np.hypot(*(X[E[:, 0]] - X[E[:, 1]]).T)
        bad = np.argsort(-np.abs(lengths - L))[:max(2, int(worst * len(E)))]
        pairs = rng.permutation(bad)
        for p, q in zip(pairs[::2], pairs[1::2]):
            a, b = E[p]
            c, d = E[q]
            old = cost(a, b) + cost(c, d)
            for (u1, v1), (u2, v2) in (((a, d), (c, b)), ((a, c), (b, d))):
                e1, e2 = (min(u1, v1), max(u1, v1)), (min(u2, v2), max(u2, v2))
                if u1 == v1 or u2 == v2 or e1 == e2 or e1 in links or e2 in links:
                    continue
                if cost(u1, v1) + cost(u2, v2) < old:
                    links -= {(min(a, b), max(a, b)), (min(c, d), max(c, d))}
                    links |= {e1, e2}
                    E[p], E[q] = e1, e2
                    swaps += 1
                    break
    return E, swaps


def _straighten(X, E, classes, fraction):
    """Move each node toward the line through its most collinear pair of neighbours."""
    ptr, nbr = _adjacency(len(X), E)
    for cls in classes:
        for i in cls:
            nb = nbr[ptr[i]:ptr[i + 1]]
            if len(nb) < 2:
                continue
            u = X[nb] - X[i]
            u /= np.linalg.norm(u, axis=1)[:, None]
            c = u @ u.T
            np.fill_diagonal(c, 2.0)
            p, q = np.unravel_index(np.argmin(c), c.shape)      # most opposite pair
            a, b = X[nb[p]], X[nb[q]]
            t = np.dot(X[i] - a, b - a) / np.dot(b - a, b - a)
            foot = a + np.clip(t, 0.0, 1.0) * (b - a)
            X[i] += fraction * (foot - X[i])
    return X


def _contract_short(X, E, min_len):
    """Merge the ends of segments shorter than min_len (union-find), drop loops/duplicates."""
    parent = np.arange(len(X))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    merged = 0
    lengths = np.hypot(*(X[E[:, 0]] - X[E[:, 1]]).T)
    for k in np.flatnonzero(lengths < min_len):
        a, b = find(E[k, 0]), find(E[k, 1])
        if a != b:
            X[a] = 0.5 * (X[a] + X[b])
            parent[b] = a
            merged += 1
    roots = np.array([find(i) for i in range(len(X))])
    E2 = roots[E]
    E2 = E2[E2[:, 0] != E2[:, 1]]
    E2 = np.unique(np.sort(E2, axis=1), axis=0)
    return X, E2, merged


def _inside(X, E, half):
    """Segments with both ends in the square [-half, half]^2."""
    ok = np.all(np.abs(X) <= half, axis=1)
    return ok[E[:, 0]] & ok[E[:, 1]]


def _compact(X, E):
    """Drop nodes without segments; renumber."""
    X, E, _ = _compact_with_map(X, E)
    return X, E


def generate(p: dict) -> Network:
    """A cropped Lindström-type network from the scene's [network] table (see module doc).

    `density` is the realised node density (nodes per L_f^2 of the cropped domain): the
    length rescale and the crop change it, so the number of generated nodes is corrected
    multiplicatively, pass by pass (at most 5), until it is within 3%; the closest pass is kept
    and must be within max(5%, 2/sqrt(nodes)). A density that this construction cannot reach (sparse networks need long links, which the rescale compresses)
    is refused.
    """
    target = p["density"]
    generation_density, best = target, None
    for passes in range(1, 6):
        try:
            net = _generate_once(p, generation_density)
        except NetworkError as err:
            raise NetworkError("network.density", f"{target:g} nodes per L_f^2 is too sparse "
                               f"for mean segment length L_f ({err.reason})") from None
        realised = len(net.nodes) / net.domain_size**2
        if best is None or abs(realised - target) < abs(best[1] - target):
            best = (net, realised)
        if abs(realised / target - 1) <= 0.03:
            break
        generation_density *= target / realised
    net, realised = best
    # a finite random network cannot hold its density closer than its sampling noise
    if abs(realised / target - 1) > max(0.05, 2.0 / np.sqrt(len(net.nodes))):
        raise NetworkError("network.density", f"{target:g} nodes per L_f^2 cannot be "
                           f"reached with mean segment length L_f at this connectivity "
                           f"(realised {realised:.3g}); choose another density")
    expected = float(np.dot(np.arange(3, 3 + len(p["valency"])), p["valency"]) /
                     np.sum(p["valency"]))
    z = statistics_connectivity(net)
    deg = net.degrees()
    xl = deg[deg >= 3]
    # 0.1, or four standard errors of the mean where a small domain has few cross-links
    if abs(z - expected) > max(0.1, 4 * xl.std() / np.sqrt(max(len(xl), 1))):
        raise NetworkError("network.density", f"at {target:g} nodes per L_f^2 the mean "
                           f"connectivity is {z:.3f}, not the valency distribution's "
                           f"{expected:.3f}; choose another density")
    net.report.update({"requested_density": target, "generation_passes": passes})
    return net


def statistics_connectivity(net: Network) -> float:
    """Mean number of segments at cross-link nodes (degree >= 3)."""
    deg = net.degrees()
    return float(deg[deg >= 3].mean()) if (deg >= 3).any() else 0.0


def _generate_once(p: dict, generation_density: float) -> Network:
    rng = np.random.default_rng(p["seed"])
    L = 1.0                 # L_f, the length unit of every network length
    size = p["domain_size"]
    half_gen = 0.5 * size / (1.0 - 2.0 * p["crop"])
    n = int(round(generation_density * (2 * half_gen) ** 2 / L**2))
    X = rng.uniform(-half_gen, half_gen, size=(n, 2))
    val = np.asarray(p["valency"], float)
    targets = rng.choice(np.arange(3, 3 + len(val)), size=n, p=val / val.sum())
    E = _link(X, targets, p["candidates"], rng)
    classes = _colour_classes(n, E)
    X = _anneal(X, E, L, p["anneal_sweeps"], p["anneal_temperature"] * L**2, 0.2 * L,
                half_gen, rng, classes)
    E, swaps = _swap_endpoints(X, E, L, rng)
    classes = _colour_classes(n, E)
    X = _straighten(X, E, classes, p["straighten"])
    X = _anneal(X, E, L, max(p["anneal_sweeps"] // 4, 1), 0.0, 0.05 * L, half_gen, rng,
                classes)
    # isotropic rescale about the centre so the mean segment length is exactly L_f (annealing
    # alone converges slowly to it; the realised density is reported)
    half = 0.5 * size
    lengths = np.hypot(*(X[E[:, 0]] - X[E[:, 1]]).T)
    scale = 1.0
    for _ in range(4):     # the mean over the segments the crop keeps (the set moves with scale)
        kept = _inside(X * scale, E, half)
        if not kept.any():
            break
        scale = L / lengths[kept].mean()
    if not kept.any() or half_gen * scale < 0.5 * size / (1.0 - p["crop"]):
        raise NetworkError("network.density", "the links are so long that scaling the mean "
                           "segment length to L_f shrinks the network below the domain plus "
                           "half the crop margin; choose a higher density (or, if "
                           "network.anneal_temperature or anneal_sweeps were changed, "
                           "settings that anneal the links toward L_f)")
    X *= scale
    X, E, merged = _contract_short(X, E, p["min_segment"] * L)
    generated_segments = len(E)
    E = E[_inside(X, E, half)]
    X, E = _compact(X, E)
    return Network(X, E, domain_size=size, report={
        "generated_nodes": n, "generated_segments": generated_segments, "endpoint_swaps": swaps,
        "merged_short_segments": merged, "generation_square": 2 * half_gen * scale,
        "length_rescale": scale})


# -- inclusion cut and cluster pruning ------------------------------------------------------

def scene_network(scene: dict) -> Network:
    """The network of a scene: network.file if given, else generated; inclusion rules applied."""
    p, inc = scene["network"], scene["inclusion"]
    if p["file"]:
        from .io import load_network
        net = load_network(p["file"])
    else:
        net = generate(p)
    return cut_inclusion(net, inc["diameter"], p["min_segment"])


def cut_inclusion(net: Network, diameter: float, min_segment: float,
                  center=(0.0, 0.0)) -> Network:
    """Apply the inclusion rules (DESIGN.md section 1) and drop clusters not attached to it.

    - a segment with both ends inside the disk is deleted;
    - a segment with exactly one end inside is cut where it meets the circle, and the cut
      point becomes an attachment node; cut points closer than min_segment along the circle
      merge into one; if the outside end is within min_segment of the circle, that end itself
      is moved radially onto the circle and becomes the attachment node (no short stub);
    - a segment with both ends outside stays, even if its chord crosses the disk, and is not
      attached;
    - every connected cluster without an attachment node is removed.
    """
    c = np.asarray(center, float)
    R = 0.5 * diameter
    X = net.nodes.copy()
    E = net.segments
    r = np.hypot(*(X - c).T)
    inside = r < R
    n_in = inside[E].sum(axis=1)
    keep = E[n_in == 0]
    crossing = E[n_in == 1]
    out_end = np.where(inside[crossing[:, 0]], crossing[:, 1], crossing[:, 0])
    in_end = np.where(inside[crossing[:, 0]], crossing[:, 0], crossing[:, 1])
    new_nodes, new_segments, attach = [], [], set()
    cut_points = []                                 # (angle, node index)
    snapped = 0
    for o, i in zip(out_end, in_end):
        if r[o] - R < min_segment:                  # outside end hugs the circle: snap it
            X[o] = c + (X[o] - c) * (R / r[o])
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
    E = np.vstack([keep, np.array(new_segments, dtype=np.int64).reshape(-1, 2)])
    E = np.unique(np.sort(E, axis=1), axis=0)
    attach = np.array(sorted(attach), dtype=np.int64)
    if attach.size == 0:
        raise NetworkError("inclusion.diameter",
                           f"an inclusion of diameter {diameter:g} L_f has no attachment "
                           "points in this network (no segment crosses its boundary)")
    # keep the clusters holding an attachment node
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
    E = E[mask]
    is_attach = np.zeros(len(X), dtype=bool)
    is_attach[attach] = True
    X, E, remap = _compact_with_map(X, E)
    report = dict(net.report)
    report.update({
        "removed_inside_segments": int((n_in == 2).sum()),
        "cut_segments": int(len(crossing)),
        "snapped_attachment_nodes": snapped,
        "passing_segments": int(_passing(net.nodes, keep, c, R)),
        "dropped_clusters": dropped_clusters,
        "dropped_cluster_segments": dropped_segments,
    })
    return Network(X, E, attachment=_remapped(is_attach, remap), domain_size=net.domain_size,
                   center=tuple(c), radius=R, report=report)


def _remapped(flags, remap):
    """Indices (in the compacted numbering) of the flagged old nodes that survived."""
    old = np.flatnonzero(flags & (remap >= 0))
    return np.sort(remap[old])


def _compact_with_map(X, E):
    """As _compact, also returning old -> new node index (-1: dropped)."""
    used = np.unique(E)
    remap = -np.ones(len(X), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return X[used].copy(), remap[E], remap


def _passing(X, E, c, R):
    """Segments with both ends outside whose chord crosses the disk."""
    a, b = X[E[:, 0]] - c, X[E[:, 1]] - c
    d = b - a
    t = np.clip(-np.einsum("ij,ij->i", a, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    closest = a + t[:, None] * d
    return np.count_nonzero(np.hypot(*closest.T) < R)


# -- statistics -----------------------------------------------------------------------------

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


def statistics(net: Network) -> dict:
    """network.json statistics; lengths in L_f, density in nodes per L_f^2."""
    lengths = net.lengths()
    deg = net.degrees()
    d = net.nodes[net.segments[:, 1]] - net.nodes[net.segments[:, 0]]
    phi = np.arctan2(d[:, 1], d[:, 0])
    area = net.domain_size**2 - np.pi * net.radius**2
    return {
        "n_nodes": int(len(net.nodes)),
        "n_segments": int(len(net.segments)),
        "mean_connectivity": statistics_connectivity(net),
        "connectivity_definition": "mean number of segments at cross-link nodes (degree >= 3)",
        "mean_degree_all_nodes": float(deg.mean()),
        "degree_histogram": {str(k): int(v) for k, v in enumerate(np.bincount(deg)) if v},
        "segment_length": {"mean": float(lengths.mean()), "std": float(lengths.std()),
                           "min": float(lengths.min()), "max": float(lengths.max())},
        "total_length": float(lengths.sum()),
        "domain_size": float(net.domain_size),
        "density": {"nodes_per_area": float(len(net.nodes) / area),
                    "length_per_area": float(lengths.sum() / area)},
        "isotropy": float(np.mean(np.cos(2 * phi))),
        "isotropy_sin": float(np.mean(np.sin(2 * phi))),
        "n_crossings": crossings(net.nodes, net.segments),
        "n_attachment_nodes": int(len(net.attachment)),
        "inclusion": {"center": list(net.center), "diameter": 2 * net.radius},
        "duplicate_nodes": int(len(net.nodes) - len(np.unique(net.nodes, axis=0))),
        **net.report,
    }
