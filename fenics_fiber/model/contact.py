"""Closest approach of the deformed fiber cells: the contact search of cross-link formation.

Each cell is taken as the chord of its two deformed vertices; candidate pairs come from a
KD-tree over the chord midpoints (scipy.spatial), and each pair's closest points are exact for
the chords (two 2D segments: their crossing point, or the nearest of the four endpoint
projections). Parameters s, t in [0, 1] run from vertex 0 to vertex 1 of each cell.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _point_segment(P, A, B):
    """Parameter in [0, 1] and distance of the point of segment AB nearest to P (vectorised)."""
    d = B - A
    t = np.clip(np.einsum("nk,nk->n", P - A, d) / np.maximum(np.einsum("nk,nk->n", d, d),
                                                               1e-300), 0.0, 1.0)
    return t, np.hypot(*(A + t[:, None] * d - P).T)


def closest_points(A0, A1, B0, B1):
    """(distance, s, t) of the closest points A0 + s (A1 - A0) and B0 + t (B1 - B0) of pairs
    of 2D segments (arrays (n, 2))."""
    n = len(A0)
    da, db = A1 - A0, B1 - B0
    cross = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    w = B0 - A0
    with np.errstate(divide="ignore", invalid="ignore"):
        s_x = (w[:, 0] * db[:, 1] - w[:, 1] * db[:, 0]) / cross
        t_x = (w[:, 0] * da[:, 1] - w[:, 1] * da[:, 0]) / cross
    crossing = (cross != 0) & (s_x >= 0) & (s_x <= 1) & (t_x >= 0) & (t_x <= 1)
    candidates = []
    t, d = _point_segment(A0, B0, B1)
    candidates.append((d, np.zeros(n), t))
    t, d = _point_segment(A1, B0, B1)
    candidates.append((d, np.ones(n), t))
    s, d = _point_segment(B0, A0, A1)
    candidates.append((d, s, np.zeros(n)))
    s, d = _point_segment(B1, A0, A1)
    candidates.append((d, s, np.ones(n)))
    D = np.stack([c[0] for c in candidates])
    best = np.argmin(D, axis=0)
    pick = np.arange(n)
    dist = D[best, pick]
    s = np.stack([c[1] for c in candidates])[best, pick]
    t = np.stack([c[2] for c in candidates])[best, pick]
    dist = np.where(crossing, 0.0, dist)
    s = np.where(crossing, s_x, s)
    t = np.where(crossing, t_x, t)
    return dist, s, t


def near_cell_pairs(P0: np.ndarray, P1: np.ndarray, reach: float) -> np.ndarray:
    """(k, 2) cell pairs (i < j) whose chords may come closer than `reach`: their midpoints
    lie within half of both chord lengths plus reach."""
    mid = 0.5 * (P0 + P1)
    half = 0.5 * np.hypot(*(P1 - P0).T).max() if len(P0) else 0.0
    pairs = cKDTree(mid).query_pairs(2 * half + reach, output_type="ndarray")
    return pairs.reshape(-1, 2)
