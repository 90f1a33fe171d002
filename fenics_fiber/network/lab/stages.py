"""Statistics of the lab generator's network after a stage, over the whole square in the
lab's units (before any crop or rescale): fiber lengths over every stored row."""
from __future__ import annotations

import numpy as np

from fenics_fiber.network.lab.state import LabState
from fenics_fiber.network.statistics import count_triangles


def stage_statistics(s: LabState) -> dict:
    """mean, median, std (n - 1), p05 (linear interpolation), min, max of the fiber lengths;
    fibers (rows); triangles (3-cycles of the simple graph) per node; nodes outside the
    square."""
    X, E = s.positions(), s.fibers()
    L = np.hypot(*(X[E[:, 0]] - X[E[:, 1]]).T)
    return {"mean": float(L.mean()), "median": float(np.median(L)),
            "std": float(L.std(ddof=1)), "p05": float(np.percentile(L, 5)),
            "min": float(L.min()), "max": float(L.max()), "fibers": int(len(E)),
            "triangles_per_node": count_triangles(E) / s.n, "nodes_outside_square": s.outside()}
