"""From raw nodes and fibers in another generator's units to an uncut network in L_f."""
from __future__ import annotations

import numpy as np

from fenics_fiber.network.graph import Network, NetworkError

MAX_SCALE_ITERATIONS = 100


def to_network(nodes: np.ndarray, fibers: np.ndarray, domain_size: float,
               report: dict) -> Network:
    """An uncut network in L_f from nodes (any length unit, centred on the origin) and fibers
    (0-based node pairs):
    1. self-loops and repeated fibers dropped (the first of each pair kept);
    2. scaled about the origin by 1/s, s the mean length of the fibers kept by step 3 (a
       fixed-point iteration, so the kept segments have mean length exactly 1 L_f);
    3. cropped to the domain_size square: a fiber is kept if both its ends are inside;
    4. unused nodes dropped (the others keep their order); segments as (smaller, larger)."""
    loops = fibers[:, 0] == fibers[:, 1]
    fibers = fibers[~loops]
    _, first = np.unique(np.sort(fibers, axis=1), axis=0, return_index=True)
    unique = fibers[np.sort(first)]
    lengths = np.hypot(*(nodes[unique[:, 0]] - nodes[unique[:, 1]]).T)
    half = 0.5 * domain_size
    scale = lengths.mean()
    for _ in range(MAX_SCALE_ITERATIONS):
        kept = (np.abs(nodes / scale).max(axis=1) <= half)[unique].all(axis=1)
        if not kept.any():
            raise NetworkError("network.domain_size", f"no fiber lies inside a "
                               f"{domain_size:g} L_f square")
        new = lengths[kept].mean()
        if new == scale:
            break
        scale = new
    X = nodes * (1.0 / scale)
    kept_fibers = unique[(np.abs(X).max(axis=1) <= half)[unique].all(axis=1)]
    used = np.unique(kept_fibers)
    remap = np.full(len(X), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return Network(X[used], np.sort(remap[kept_fibers], axis=1), domain_size=domain_size,
                   report=dict(report, self_loops_dropped=int(loops.sum()),
                               duplicate_fibers_dropped=int(len(fibers) - len(unique)),
                               scale_network_units_per_Lf=float(scale),
                               full_domain_Lf=float(2 * np.abs(nodes).max() / scale)))
