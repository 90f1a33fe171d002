"""A fiber network: nodes, straight segments, attachment nodes and the inclusion disks.

Units: lengths in L_f (the mean segment length, the unit). The square domain of side
`domain_size` is centred on the origin. A "segment" (the paper's fiber) joins two nodes;
segments that cross in the plane are not connected (quasi-2D). With several inclusions,
`center` and `radius` are the first one's and `centers`, `radii` list them all (None: one
inclusion).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fenics_fiber.errors import FenicsFiberError


class NetworkError(FenicsFiberError, ValueError):
    """Impossible network parameters; str() names the parameter."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.reason = message
        super().__init__(f"scene key '{key}': {message}")


@dataclass
class Network:
    """Nodes, segments, attachment nodes, domain and inclusion of a fiber network (lengths in
    L_f)."""
    nodes: np.ndarray                  # (n, 2) reference coordinates, L_f
    segments: np.ndarray               # (m, 2) node indices
    attachment: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    domain_size: float = 23.0
    center: tuple = (0.0, 0.0)
    radius: float = 1.0                # inclusion radius
    report: dict = field(default_factory=dict)   # what generation / cut / pruning did
    centers: tuple | None = None       # every inclusion centre when there are several
    radii: tuple | None = None         # ... and every radius

    def inclusion_centers(self) -> np.ndarray:
        """(k, 2) the centre of every inclusion, the first being `center`."""
        return np.array(self.centers if self.centers else [self.center], dtype=float)

    def inclusion_radii(self) -> np.ndarray:
        """(k,) the radius of every inclusion, the first being `radius`."""
        if self.radii:
            return np.array(self.radii, dtype=float)
        return np.full(len(self.inclusion_centers()), float(self.radius))

    def attachment_owner(self) -> np.ndarray:
        """The inclusion (index into inclusion_centers) each attachment node sits on: the
        one whose circle is nearest."""
        return nearest_circle(self.nodes[self.attachment], self.inclusion_centers(),
                              self.inclusion_radii())

    def lengths(self) -> np.ndarray:
        """Reference length of every segment."""
        d = self.nodes[self.segments[:, 1]] - self.nodes[self.segments[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    def degrees(self) -> np.ndarray:
        """Number of segments at every node."""
        return np.bincount(self.segments.ravel(), minlength=len(self.nodes))


def nearest_circle(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """The index of the circle (centres, radii) nearest to each point."""
    d = np.hypot(*(points[:, None] - centers[None]).transpose(2, 0, 1))
    return np.argmin(np.abs(d - radii[None]), axis=1)


def compact_with_map(X, E):
    """As _compact, also returning old -> new node index (-1: dropped)."""
    used = np.unique(E)
    remap = -np.ones(len(X), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return X[used].copy(), remap[E], remap

