"""Cross-link formation and rupture as the continuation's event hook (solver/events.py).

Formation ([mechanisms.formation]): two segments that are not joined through a node and not
linked before form one rigid link when the deformed distance of their closest points falls
below `capture_distance` (L_f), if the angle between the two cells is at most `max_angle`.
A pair counts only if it was farther apart than the capture distance in the reference
(it is pushed into contact), or, with `exclude_crossings = false`, if it crosses there (it is
then bonded where it crosses at the first event). Its excess is (capture - distance) /
capture. Rupture ([mechanisms.rupture]): a formed link breaks when the magnitude of the force
it transmits reaches `critical_force` pi^2 EI / L_f^2 (segment Euler loads, L_f = 1); its
excess is |F| / F_c - 1. With applies_to = "all" a welded segment end at a joint of the
network (model/joints.py) is released by the axial or the interaction criterion of its
forces. Each event applies the most overloaded candidate (ties: the lowest
segment pair), and a broken pair does not link again. See docs/model.md section 9.
"""
from __future__ import annotations

import math

import numpy as np

from fenics_fiber.model.contact import NearPairs, closest_points, distance_bound, segments_distance
from fenics_fiber.model.crosslinks import CrossLinks
from fenics_fiber.model.joints import JointWelds
from fenics_fiber.solver.records import ContinuationError

LINK_MEASURES = ("links", "links_formed", "links_broken")
REACH = 2.0     # x capture distance: pairs this close are candidates (a continuous excess)
TIE = 1e-9      # x capture distance: closer distances are the same (ties)
INTERIOR_SAMPLES = (0.2, 0.4, 0.6, 0.8)   # fractions of a step checked for a passing contact


class LinkEvents:
    """The EventHook of the formation and rupture mechanisms on one fiber mesh."""

    def __init__(self, links: CrossLinks, cell_segment: np.ndarray, nodes: np.ndarray,
                 segments: np.ndarray, EI: float, formation, rupture,
                 joints: JointWelds | None = None):
        """cell_segment: the segment of each cell; nodes, segments: the reference network
        (L_f); formation, rupture: the scene's mechanism tables; joints: the welds of the
        split joints (rupture applies_to = 'all')."""
        self.links, self.cell_segment, self.joints = links, cell_segment, joints
        self.nodes, self.segments = nodes, segments
        self.formation = formation if formation.enabled else None
        self.rupture = rupture if rupture.enabled else None
        on = [t for t in (self.formation, self.rupture) if t is not None]
        self.tolerance = min(t.event_tolerance for t in on)
        if self.formation is not None:
            self.capture = formation.capture_distance
            self.cos_max = math.cos(math.radians(formation.max_angle))
        if self.rupture is not None:
            self.critical_force = rupture.critical_force * math.pi ** 2 * EI
            self.critical = np.array([self.critical_force,
                                      rupture.critical_shear * math.pi ** 2 * EI,
                                      rupture.critical_moment * EI])
        self._known = np.zeros(0, dtype=np.int64)   # segment pair keys tested so far
        self._ok = np.zeros(0, dtype=bool)           # ... and whether they may form
        self._near = NearPairs(self._eligible)

    # -- formation ------------------------------------------------------------------------
    def _reference_ok(self, sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
        """May each segment pair (sa < sb) form a link, by the reference geometry? (Cached:
        sorted keys and their answers.)"""
        keys = sa * len(self.segments) + sb
        new = np.setdiff1d(keys, self._known)
        if new.size:
            a = self.segments[new // len(self.segments)]
            b = self.segments[new % len(self.segments)]
            shared = (a[:, :1] == b).any(axis=1) | (a[:, 1:] == b).any(axis=1)
            P = self.nodes
            d = segments_distance(P[a[:, 0]], P[a[:, 1]], P[b[:, 0]], P[b[:, 1]])
            crossing_ok = (d == 0) & (not self.formation.exclude_crossings)
            ok = ~shared & ((d > self.capture) | crossing_ok)
            known, answers = np.concatenate([self._known, new]), np.concatenate([self._ok, ok])
            order = np.argsort(known)
            self._known, self._ok = known[order], answers[order]
        return self._ok[np.searchsorted(self._known, keys)]

    def _nodes(self, w: np.ndarray) -> np.ndarray:
        """(cells, 3, 2) deformed positions of every cell's nodes."""
        blocks = self.links.cell_blocks
        return self.links.X[blocks] + w.reshape(-1, 3)[blocks][..., :2]

    def _eligible(self, pairs: np.ndarray) -> np.ndarray:
        """Which cell pairs (k, 2) lie on two segments that may ever link, by the reference."""
        seg = np.sort(self.cell_segment[pairs], axis=1)
        keep = seg[:, 0] != seg[:, 1]
        if keep.any():
            keep[keep] = self._reference_ok(seg[keep, 0], seg[keep, 1])
        return keep

    def _candidate_pairs(self, nodes: np.ndarray, reach: float):
        """Eligible cell pairs whose curves may come closer than `reach` and whose segments
        are not linked: (cells (k, 2), xi guesses (k, 2), segments (k, 2)), end a on the
        lower segment."""
        links, m = self.links, len(self.segments)
        pairs, xi = self._near(nodes, reach)
        seg = self.cell_segment[pairs]
        swap = seg[:, 0] > seg[:, 1]
        pairs, xi, seg = (np.where(swap[:, None], a[:, ::-1], a) for a in (pairs, xi, seg))
        if len(links.pairs):
            keep = ~np.isin(seg[:, 0] * m + seg[:, 1], links.pairs[:, 0] * m + links.pairs[:, 1])
            pairs, xi, seg = pairs[keep], xi[keep], seg[keep]
        return pairs, xi, seg

    def _closest(self, w: np.ndarray, nodes: np.ndarray, pairs, xi, seg) -> dict:
        """The candidates among the cell pairs at state w: one per segment pair (its closest
        points), within REACH capture distances and max_angle."""
        near = distance_bound(nodes, pairs) < REACH * self.capture    # the others stay out
        pairs, xi, seg = pairs[near], xi[near], seg[near]
        gap, sa, sb = closest_points(nodes[pairs[:, 0]], nodes[pairs[:, 1]], xi[:, 0],
                                     xi[:, 1])
        # the angle of the cells' chords (the tangents at two closest interior points are
        # parallel whatever the cells' directions)
        ta, tb = (nodes[pairs[:, k], 1] - nodes[pairs[:, k], 0] for k in (0, 1))
        cos = np.abs((ta * tb).sum(axis=1)) / np.maximum(
            np.hypot(*ta.T) * np.hypot(*tb.T), 1e-300)
        keep = (gap < REACH * self.capture) & (cos >= self.cos_max - 1e-12)
        pairs, seg, cos = pairs[keep], seg[keep], cos[keep]
        xi = np.stack([sa[keep], sb[keep]], axis=1)
        dist = np.hypot(*self.links.offsets(w, pairs, xi)[0].T)   # as the link will see it
        order = np.lexsort((dist, seg[:, 1], seg[:, 0]))          # per pair: the closest first
        first = np.unique(seg[order] @ np.array([len(self.segments), 1]), return_index=True)[1]
        pick = order[first]
        return {"cells": pairs[pick], "xi": xi[pick], "segments": seg[pick],
                "distance": dist[pick],
                "angle_deg": np.degrees(np.arccos(np.clip(cos[pick], 0.0, 1.0)))}

    def contacts(self, w: np.ndarray) -> dict:
        """The formation candidates at state w, one per eligible segment pair whose cells
        come closer than REACH capture distances, at its closest points (model/contact.py):
        arrays cells (k, 2), xi (k, 2), segments (k, 2), distance, angle_deg (k,)."""
        nodes = self._nodes(w)
        return self._closest(w, nodes, *self._candidate_pairs(nodes, REACH * self.capture))

    def _near_line(self, x_a: np.ndarray, x_b: np.ndarray):
        """The candidates (cells, xi, segments) of formation anywhere on the straight line
        from state x_a to x_b: the pairs within reach at x_b widened by twice the largest
        displacement change; None where those are more than a contact search serves (the
        states far apart: no estimate from the line)."""
        motion = float(np.abs((x_b - x_a).reshape(-1, 3)[:, :2]).max()) if x_a.size else 0.0
        try:
            return self._candidate_pairs(self._nodes(x_b), REACH * self.capture + 2 * motion)
        except OverflowError:
            return None

    def _formation_excess(self, w: np.ndarray, candidates) -> float:
        """The formation excess at state w among the candidates (-inf: none within reach)."""
        d = self._closest(w, self._nodes(w), *candidates)["distance"]
        return (self.capture - d.min()) / self.capture if d.size else -math.inf

    def interior_excess(self, x_a: np.ndarray, x_b: np.ndarray) -> tuple[float, float]:
        """The largest formation excess at INTERIOR_SAMPLES states on the straight line from
        state x_a to x_b, and where (fraction of the way): a pair that comes within the
        capture distance inside a step and leaves it again (none where no candidates are
        found near the line: `_near_line`)."""
        if self.formation is None:
            return -math.inf, 0.5
        candidates = self._near_line(x_a, x_b)
        best = (-math.inf, 0.5)
        if candidates is None:
            return best
        for t in INTERIOR_SAMPLES:
            excess = self._formation_excess((1 - t) * x_a + t * x_b, candidates)
            if excess > best[0]:
                best = (excess, t)
        return best

    def excess_near(self, x_a: np.ndarray, x_b: np.ndarray):
        """w -> the formation excess at a state w near the straight line from x_a to x_b (the
        event location's estimate between solved states, solver/events.py), from the pairs
        near that line (found once); None when formation is not what is exceeded at x_b
        (rupture: a stiff link's force between solved states is no estimate of its force;
        joint ends need the assembled internal force; no candidates near the line:
        `_near_line`)."""
        if self.formation is None or self.joints is not None:
            return None
        candidates = self._near_line(x_a, x_b)
        if candidates is None:
            return None

        def excess(w: np.ndarray) -> float:
            best = self._formation_excess(w, candidates)
            return best if best > -math.inf else -1.0
        if self.rupture is not None and len(self.links):
            force = np.hypot(*self.links.forces(x_b)[0].T).max() / self.critical_force - 1.0
            if force > excess(x_b):        # what _candidates applies at x_b
                return None
        return excess

    # -- the hook -------------------------------------------------------------------------
    def _joint_candidate(self, cont):
        """(excess, "joint", data) of the most overloaded welded end at the state of cont:
        |N| / N_c - 1 (axial), or sqrt((N/N_c)^2 + (V/V_c)^2 + (M/M_c)^2) - 1
        (interaction); exact ties: the first end (the lowest segment)."""
        welded = np.flatnonzero(self.joints.welded())
        if not welded.size:
            return (-math.inf, None, None)
        fint = cont.internal_force()
        forces = self.joints.end_forces(fint.array_r, cont.x.array_r, self.links.X)[welded]
        fint.destroy()
        if self.rupture.criterion == "axial":
            ratio = np.abs(forces[:, 0]) / self.critical[0]
        else:
            ratio = np.hypot.reduce(forces / self.critical, axis=1)
        k = int(np.argmax(ratio))
        return (ratio[k] - 1.0, "joint", {"end": int(welded[k]), "forces": forces[k]})

    def _candidates(self, cont):
        """(excess, what, data) of the most overloaded event at the state of cont (what
        None: none)."""
        w = cont.x.array_r
        best = (-math.inf, None, None)
        if self.formation is not None:
            try:
                c = self.contacts(w)
            except OverflowError as err:     # a diverged iterate that Newton accepted
                raise ContinuationError(f"no contact search at this state: {err}",
                                        cont.problem.lam, cont.lam) from None
            if len(c["distance"]):           # the closest pair, also when not yet within;
                # equal distances (a segment end reaching a node of several segments) are
                # ties to round-off, broken by the lowest pair (contacts are ordered by pair)
                near = c["distance"] <= c["distance"].min() + TIE * self.capture
                k = int(np.flatnonzero(near)[0])
                best = ((self.capture - c["distance"][k]) / self.capture, "formation",
                        {key: v[k] for key, v in c.items()})
        if self.rupture is not None and len(self.links):
            force = np.hypot(*self.links.forces(w)[0].T)
            k = int(np.argmax(force))
            excess = force[k] / self.critical_force - 1.0
            if excess > best[0]:
                best = (excess, "rupture", {"link": k, "force": force[k]})
        if self.joints is not None:
            joint = self._joint_candidate(cont)
            if joint[0] > best[0]:
                best = joint
        return best

    def excess(self, cont) -> float:
        """How far the current state is past the nearest criterion (> 0: an event)."""
        excess = self._candidates(cont)[0]
        return excess if excess > -math.inf else -1.0

    def apply(self, cont) -> dict:
        """Form or break the most overloaded link, or release the most overloaded joint
        end; returns the event's record."""
        w = cont.x.array_r
        excess, what, data = self._candidates(cont)
        if what == "joint":
            k, (N, V, M) = data["end"], data["forces"]
            position = self.links.X[self.joints.block[k]] + w.reshape(-1, 3)[
                self.joints.block[k], :2]
            cut = self.joints.release(k, np.array(w))
            return {"kind": "joint_released", "node": int(self.joints.node[k]),
                    "segment": int(self.joints.segment[k]), "position": position.tolist(),
                    "force": float(N), "shear": float(V), "moment": float(M),
                    "detached": cut}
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

    def keeps_equilibrium(self, record: dict) -> bool:
        """Whether the change `record` leaves the state an equilibrium: a link forms
        stress-free (its gap and rotation mismatch are zero at the state it forms at, so the
        residual is unchanged); a break or a released joint end changes the forces."""
        return record["kind"] == "link_formed"

    def measures(self) -> dict:
        """Of the current links: how many exist, formed and broken so far."""
        formed = len(self.links.pairs)
        return dict(zip(LINK_MEASURES, (len(self.links), formed, formed - len(self.links)))) \
            | (self.joints.measures() if self.joints is not None else {})
