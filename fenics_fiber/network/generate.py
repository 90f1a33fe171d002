"""Quasi-2D Lindström-type random fiber networks: the generator.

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

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from fenics_fiber.network.graph import Network, NetworkError, compact_with_map
from fenics_fiber.network.statistics import statistics_connectivity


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


def adjacency(n, E):
    """CSR adjacency: for node i, neighbours nbr[ptr[i]:ptr[i+1]]."""
    both = np.concatenate([E, E[:, ::-1]])
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(both[:, 0], minlength=n), out=ptr[1:])
    return ptr, both[:, 1]


def colour_classes(n, E):
    """Independent sets of nodes (greedy graph colouring): no two nodes of a set share a
    segment, so their moves change disjoint segments."""
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(E.tolist())
    colour = nx.greedy_color(g, strategy="largest_first")
    col = np.array([colour[i] for i in range(n)])
    return [np.flatnonzero(col == c) for c in range(col.max() + 1)]


def _gather(ptr, nbr, nodes):
    return [nbr[ptr[a]:ptr[a + 1]] for a in nodes]


def _anneal(X, E, L, sweeps, T0, step0, box, rng, classes):
    ptr, nbr = adjacency(len(X), E)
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


def straighten(X, E, classes, fraction):
    """Move each node toward the line through its most collinear pair of neighbours."""
    ptr, nbr = adjacency(len(X), E)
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
    X, E, _ = compact_with_map(X, E)
    return X, E


def generate(p) -> Network:
    """A cropped Lindström-type network from the scene's [network] table (see module doc).

    `density` is the realised node density (nodes per L_f^2 of the cropped domain): the
    length rescale and the crop change it, so the number of generated nodes is corrected
    multiplicatively, pass by pass (at most 5), until it is within 3%; the closest pass is kept
    and must be within max(5%, 2/sqrt(nodes)). A density that this construction cannot reach
    (sparse networks need long links, which the rescale compresses) is refused.
    """
    target = p.density
    generation_density, best = target, None
    for passes in range(1, 6):
        try:
            net = _generate_once(p, generation_density)
        except NetworkError as err:
            raise NetworkError("network.density", f"{target:g} nodes per L_f^2 is too sparse "
                               f"for mean segment length L_f ({err.reason})") from None
        realised = len(net.nodes) / net.domain_size**2
        if realised == 0:
            raise NetworkError("network.density", f"{target:g} nodes per L_f^2 leave no node "
                               "in the domain with these generator settings")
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
    expected = float(np.dot(np.arange(3, 3 + len(p.valency)), p.valency) /
                     np.sum(p.valency))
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


def _generate_once(p, generation_density: float) -> Network:
    rng = np.random.default_rng(p.seed)
    L = 1.0                 # L_f, the length unit of every network length
    size = p.domain_size
    half_gen = 0.5 * size / (1.0 - 2.0 * p.crop)
    n = int(round(generation_density * (2 * half_gen) ** 2 / L**2))
    X = rng.uniform(-half_gen, half_gen, size=(n, 2))
    val = np.asarray(p.valency, float)
    targets = rng.choice(np.arange(3, 3 + len(val)), size=n, p=val / val.sum())
    E = _link(X, targets, p.candidates, rng)
    classes = colour_classes(n, E)
    X = _anneal(X, E, L, p.anneal_sweeps, p.anneal_temperature * L**2, 0.2 * L,
                half_gen, rng, classes)
    E, swaps = _swap_endpoints(X, E, L, rng)
    classes = colour_classes(n, E)
    X = straighten(X, E, classes, p.straighten)
    X = _anneal(X, E, L, max(p.anneal_sweeps // 4, 1), 0.0, 0.05 * L, half_gen, rng,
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
    if not kept.any() or half_gen * scale < 0.5 * size / (1.0 - p.crop):
        raise NetworkError("network.density", "the links are so long that scaling the mean "
                           "segment length to L_f shrinks the network below the domain plus "
                           "half the crop margin; choose a higher density (or, if "
                           "network.anneal_temperature or anneal_sweeps were changed, "
                           "settings that anneal the links toward L_f)")
    X *= scale
    X, E, merged = _contract_short(X, E, p.min_segment * L)
    generated_segments = len(E)
    E = E[_inside(X, E, half)]
    X, E = _compact(X, E)
    return Network(X, E, domain_size=size, report={
        "generated_nodes": n, "generated_segments": generated_segments, "endpoint_swaps": swaps,
        "merged_short_segments": merged, "generation_square": 2 * half_gen * scale,
        "length_rescale": scale})

