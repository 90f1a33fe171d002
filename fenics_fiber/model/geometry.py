"""Single-beam layouts as line meshes: node coordinates, 2-node cells and named nodes."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Layout:
    """Points, cells and named nodes of a single-beam layout."""
    points: np.ndarray                  # (n, 2) reference coordinates
    cells: np.ndarray                   # (m, 2) node indices, one straight cell each
    nodes: dict[str, int] = field(default_factory=dict)   # named node -> index in points


def polyline(vertices: list[tuple[float, float]], elements_per_member: int) -> Layout:
    """Straight members between consecutive vertices, each split into equal cells."""
    pts = [np.asarray(vertices[0], dtype=float)]
    for a, b in zip(vertices[:-1], vertices[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        for k in range(1, elements_per_member + 1):
            pts.append(a + (b - a) * k / elements_per_member)
    points = np.array(pts)
    n = len(points)
    cells = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    return Layout(points, cells)


def from_scene(geom) -> Layout:
    """The layout of a scene's [geometry] table (straight beam or toggle frame)."""
    ne = geom.elements
    if geom.type == "straight":
        phi = math.radians(geom.angle)
        end = (geom.length * math.cos(phi), geom.length * math.sin(phi))
        lay = polyline([(0.0, 0.0), end], ne)
        lay.nodes = {"start": 0, "end": len(lay.points) - 1}
        return lay
    if geom.type == "toggle":
        b, h = geom.half_span, geom.rise
        lay = polyline([(0.0, 0.0), (b, h), (2 * b, 0.0)], ne)
        lay.nodes = {"start": 0, "apex": ne, "end": 2 * ne}
        return lay
    raise ValueError(geom.type)
