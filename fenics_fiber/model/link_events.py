"""Cross-link formation and rupture as the continuation's event hook (solver/events.py).

Formation ([mechanisms.formation]): two segments that are not joined through a node and not
linked before form one rigid link when the deformed distance of their closest points falls
below `capture_distance` (L_f), if the angle between the two cells is at most `max_angle`.
A pair counts only if it was farther apart than the capture distance in the reference
(it is pushed into contact), or, with `exclude_crossings = false`, if it crosses there (it is
then bonded where it crosses at the first event). Its excess is (capture - distance) /
capture. Rupture ([mechanisms.rupture]): a formed link breaks when the magnitude of the force
it transmits reaches `critical_force` pi^2 EI / L_f^2 (segment Euler loads, L_f = 1); its
excess is |F| / F_c - 1. Each event applies the most overloaded candidate (ties: the lowest
segment pair), and a broken pair does not link again. See docs/model.md section 9.
"""
from __future__ import annotations

import math

import numpy as np

from fenics_fiber.model.contact import closest_points, near_cell_pairs
from fenics_fiber.model.crosslinks import CrossLinks

LINK_MEASURES = ("links", "links_formed", "links_broken")


class LinkEvents:
    """The EventHook of the formation and rupture mechanisms on one fiber mesh."""

    def __init__(self, links: CrossLinks, cell_segment: np.ndarray, nodes: np.ndarray,
                 segments: np.ndarray, EI: float, formation: dict, rupture: dict):
        """cell_segment: the segment of each cell; nodes, segments: the reference network
        (L_f); formation, rupture: the scene's mechanism tables."""
        self.links, self.cell_segment = links, cell_segment
        self.nodes, self.segments = nodes, segments
        self.formation = formation if formation["enabled"] else None
        self.rupture = rupture if rupture["enabled"] else None
        on = [t for t in (self.formation, self.rupture) if t is not None]
        self.tolerance = min(t["event_tolerance"] for t in on)
        if self.formation is not None:
            self.capture = formation["capture_distance"]
            self.cos_max = math.cos(math.radians(formation["max_angle"]))
        if self.rupture is not None:
            self.critical_force = rupture["critical_force"] * math.pi ** 2 * EI
        self._eligible = {}              # segment pair key -> may it form (reference test)

    # -- formation ------------------------------------------------------------------------
    def _reference_ok(self, sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
        """May each segment pair (sa < sb) form a link, by the reference geometry?"""
        m = len(self.segments)
        keys = sa * m + sb
        unknown = np.array([k not in self._eligible for k in keys.tolist()], bool)
        if unknown.any():
            a, b = self.segments[sa[unknown]], self.segments[sb[unknown]]
            shared = (a[:, :1] == b).any(axis=1) | (a[:, 1:] == b).any(axis=1)
            P = self.nodes
            d = closest_points(P[a[:, 0]], P[a[:, 1]], P[b[:, 0]], P[b[:, 1]])[0]
            crossing_ok = (d == 0) & (not self.formation["exclude_crossings"])
            ok = ~shared & ((d > self.capture) | crossing_ok)
            self._eligible.update(zip(keys[unknown].tolist(), ok.tolist()))
        return np.array([self._eligible[k] for k in keys.tolist()], bool)

    def contacts(self, w: np.ndarray) -> dict:
        """The formation candidates at state w, one per eligible segment pair within reach:
        arrays cells (k, 2), xi (k, 2), segments (k, 2), distance, angle_deg (k,)."""
        links = self.links
        blocks = links.cell_blocks[:, :2]
        P = links.X[blocks] + w.reshape(-1, 3)[blocks][..., :2]        # (cells, 2, 2)
        pairs = near_cell_pairs(P[:, 0], P[:, 1], self.capture)
        seg = self.cell_segment[pairs]
        pairs = np.where((seg[:, :1] > seg[:, 1:]), pairs[:, ::-1], pairs)
        seg = np.sort(seg, axis=1)
        keep = seg[:, 0] != seg[:, 1]
        if len(links.pairs):
            linked = set((links.pairs[:, 0] * len(self.segments) + links.pairs[:, 1]).tolist())
            keep &= ~np.isin(seg[:, 0] * len(self.segments) + seg[:, 1], list(linked))
        pairs, seg = pairs[keep], seg[keep]
        ok = self._reference_ok(seg[:, 0], seg[:, 1]) if len(seg) else np.zeros(0, bool)
        pairs, seg = pairs[ok], seg[ok]
        A, B = P[pairs[:, 0]], P[pairs[:, 1]]
        _, s, t = closest_points(A[:, 0], A[:, 1], B[:, 0], B[:, 1])
        xi = np.stack([s, t], axis=1)
        dist = np.hypot(*links.offsets(w, pairs, xi)[0].T)
        da, db = A[:, 1] - A[:, 0], B[:, 1] - B[:, 0]
        cos = np.abs((da * db).sum(axis=1)) / np.maximum(
            np.hypot(*da.T) * np.hypot(*db.T), 1e-300)
        near = (dist < self.capture) & (cos >= self.cos_max - 1e-12)
        order = np.lexsort((dist, seg[:, 1], seg[:, 0]))      # per pair: the closest first
        order = order[near[order]]
        first = np.unique(seg[order] @ np.array([len(self.segments), 1]), return_index=True)[1]
        pick = order[first]
        return {"cells": pairs[pick], "xi": xi[pick], "segments": seg[pick],
                "distance": dist[pick],
                "angle_deg": np.degrees(np.arccos(np.clip(cos[pick], 0.0, 1.0)))}

    # -- the hook -------------------------------------------------------------------------
    def _candidates(self, w: np.ndarray):
        """(excess, what, data) of the most overloaded event at w (what None: none)."""
        best = (-math.inf, None, None)
        if self.formation is not None:
            c = self.contacts(w)
            if len(c["distance"]):
                k = int(np.argmin(c["distance"]))      # contacts are ordered by pair
                best = ((self.capture - c["distance"][k]) / self.capture, "formation",
                        {key: v[k] for key, v in c.items()})
        if self.rupture is not None and len(self.links):
            force = np.hypot(*self.links.forces(w)[0].T)
            k = int(np.argmax(force))
            excess = force[k] / self.critical_force - 1.0
            if excess > best[0]:
                best = (excess, "rupture", {"link": k, "force": force[k]})
        return best

    def excess(self, cont) -> float:
        """How far the current state is past the nearest criterion (> 0: an event)."""
        excess = self._candidates(cont.x.array_r)[0]
        return excess if excess > -math.inf else -1.0

    def apply(self, cont) -> dict:
        """Form or break the most overloaded link; returns the event's record."""
        w = cont.x.array_r
        excess, what, data = self._candidates(w)
        if what == "formation":
            (ca, cb), (xa, xb) = data["cells"], data["xi"]
            self.links.add(w, int(ca), float(xa), int(cb), float(xb), tuple(data["segments"]))
            x = self.links.points(w, data["cells"][None], data["xi"][None])[0][0]
            return {"kind": "link_formed", "segments": [int(s) for s in data["segments"]],
                    "position": [float(v) for v in x.mean(axis=0)],
                    "distance": float(data["distance"]), "angle_deg": float(data["angle_deg"])}
        k = data["link"]
        x = self.links.points(w, self.links.cells[k:k + 1], self.links.xi[k:k + 1])[0][0]
        record = {"kind": "link_broken", "segments": [int(s) for s in self.links.segments[k]],
                  "position": [float(v) for v in x.mean(axis=0)], "force": float(data["force"])}
        self.links.remove(k)
        return record

    def measures(self) -> dict:
        """Of the current links: how many exist, formed and broken so far."""
        formed = len(self.links.pairs)
        return dict(zip(LINK_MEASURES, (len(self.links), formed, formed - len(self.links))))
