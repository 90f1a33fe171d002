"""The memory metrics of one network run, from its saved states (DIR/metrics.json).

Reads DIR/results.json (the states and their files) and DIR/fibers.npz; solves nothing. For
each level: the contracted state (last contraction state at eps_r = level), the recovered
state (last state of the recovery from that level) and the recovery path. Definitions in
fenics_fiber.metrics and docs/metrics.md. Over the ranks of a communicator (a run on K
ranks) the levels are shared out, each computed by the same code as on one rank.
"""
from __future__ import annotations

import copy
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fenics_fiber.analysis import metrics as m
from fenics_fiber.analysis.metrics import REGIONS
from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.files import DamagedFile, load_arrays, read_json, write_json

R_MAX = 8.0                    # L_f: extent of the radial profiles
XI_FLOOR = 1e-9                # L_f: total defects below this are round-off (k undefined)
CHI_FLOOR = XI_FLOOR**2        # L_f^2: chi (a mean squared displacement) below is round-off


def cycle_states(states: list, cycle: int = 1, stage: str | None = None) -> list:
    """The states of one cycle (and stage) of a load program: cycle 1 without a stage is the
    whole contraction_recovery program; the train_sweep program's sweep is stage "sweep"."""
    return [s for s in states if s.get("cycle", 1) == cycle and s.get("stage") == stage]


def inclusion_strains(state: dict) -> list:
    """The strain of every inclusion at a state (one inclusion: its eps_r)."""
    return state.get("inclusion_strains", [state["eps_r"]])


def all_at(state: dict, level: float, scene: dict | None = None) -> bool:
    """Whether every inclusion of the state is at its strain of `level`: the level times
    the scene's inclusion.strain_ratios (none given: the level)."""
    ratios = (scene or {}).get("inclusion", {}).get("strain_ratios") or []
    strains = inclusion_strains(state)
    return all(abs(e - level * (ratios[i] if ratios else 1.0)) < 1e-9
               for i, e in enumerate(strains))


class RunMetrics:
    """The metrics of one run directory from its verified results, fiber geometry and saved
    states, around its first inclusion (for_inclusion: around another one, the others being
    holes in the matrix)."""
    def __init__(self, run_dir: Path, comm=None):
        """comm: the ranks that share the levels' metrics (every rank gets every level);
        None: this process alone."""
        self.dir = Path(run_dir)
        self.comm = comm
        self.doc = read_json(self.dir / "results.json", "results")
        if "states" not in self.doc or "files" not in self.doc:
            raise DamagedFile(self.dir / "results.json", "not the results of a network run")
        self.run_geo = m.FiberGeometry.from_arrays(load_arrays(
            self.dir / "fibers.npz", self.doc["files"].get("fibers.npz"), "fiber geometry"))
        self.centers = self.run_geo.inclusion_centers()
        self.radii = self.run_geo.inclusion_radii()
        self.edges = m.bin_edges(R_MAX)
        self.r = m.bin_centres(self.edges)
        mp = self.doc["scene"]["metrics"]
        self.threshold = (mp["tension_threshold"], mp["force_floor"])
        self._around_inclusion(0)

    def for_inclusion(self, k: int) -> "RunMetrics":
        """The same run's metrics around inclusion k (an index into the centres); nothing is
        read again."""
        other = copy.copy(self)
        other._around_inclusion(k)
        return other

    def _around_inclusion(self, k: int):
        """The geometry, regions and reference density around inclusion k."""
        centers, radii = self.centers, self.radii
        self.geo = g = replace(self.run_geo, center=centers[k],
                               radius=float(radii[k])) if k else self.run_geo
        self.holes = [(c, r) for i, (c, r) in enumerate(zip(centers, radii)) if i != k]
        self.band = k == 0 and len(centers) > 1     # the between-inclusion metrics
        self.areas = m.annulus_areas(g.center, g.radius, 0.5 * g.domain_size, self.edges,
                                     holes=self.holes)
        self.region = {h: (g.seg_r >= 0) & (g.seg_r < h) for h in REGIONS}
        near = g.sample_r < max(REGIONS) + m.KERNEL_CUT * m.BANDWIDTH + 1.0
        self.near = near
        self.ref_points = g.sample_X[near]
        self.points_in = {h: (g.sample_r[near] >= 0) & (g.sample_r[near] < h) for h in REGIONS}
        self._rho_ref = self._density(np.zeros_like(self.ref_points))

    def _state(self, entry) -> m.FiberState:
        return m.FiberState.from_arrays(load_arrays(self.dir / entry["state_file"],
                                                    entry.get("state_sha256"), "state"))

    def _density(self, u_near: np.ndarray) -> dict:
        """Mean kernel density at the deformed positions of each region's points."""
        pts = self.ref_points + u_near
        widest = self.points_in[max(REGIONS)]
        rho = m.kde_density(pts, self.geo.sample_weight[self.near], pts[widest])
        return {h: float(rho[self.points_in[h][widest]].mean()) for h in REGIONS}

    def _u_near(self, st: m.FiberState) -> np.ndarray:
        return self.geo.sample_displacement(st.w)[self.near]

    def describe(self, st: m.FiberState) -> dict:
        """Per-state metrics that need no second state."""
        g = self.geo
        chord, mid = st.chords(g)
        S_f = m.order_parameter(chord, mid, g.center)
        S = m.binned_mean(S_f, g.seg_r, self.edges)
        dS = m.gradient_magnitude(S, m.DR, g.fiber_length)
        u_near = self._u_near(st)
        rho = self._density(u_near)
        return {
            "S": S, "dSdr": dS,
            "dSdr_r": {h: m.region_mean(dS, self.r, h) for h in REGIONS},
            **self.force_fractions(st, REGIONS),
            "rho": {h: rho[h] / self._rho_ref[h] for h in REGIONS},
            "W": {h: float(st.energy[self.region[h]].sum()) for h in REGIONS},
            "energy_total": float(st.energy.sum()),
            "max_displacement": float(np.abs(u_near).max()),
        }

    def force_fractions(self, st: m.FiberState, regions) -> dict:
        """Tension and compression fractions per region, with the stated force threshold."""
        thr = m.force_threshold(st.N, *self.threshold)
        L = self.geo.seg_length
        return {"tension_fraction": {h: m.tension_fraction(st.N, L, self.region[h], thr)
                                     for h in regions},
                "compression_fraction": {h: m.tension_fraction(-st.N, L, self.region[h], thr)
                                         for h in regions},
                "force_threshold": thr}

    def defects(self, xi: np.ndarray) -> dict:
        """Areal density profile of per-fiber defects xi and its region sums and means."""
        L_f = self.geo.fiber_length
        psi = m.areal_density(xi, self.geo.seg_r, self.edges, self.areas, L_f)
        return {"profile": psi,
                "region_mean": {h: m.region_mean(psi, self.r, h) for h in REGIONS},
                "region_total": {h: float(xi[self.region[h]].sum() / L_f) for h in REGIONS}}

    def heterogeneity(self, u_near: np.ndarray, h: float) -> float:
        """chi of the permanent displacement field within h of the inclusion surface
        (docs/metrics.md)."""
        g = self.geo
        sel = self.points_in[h]
        extent = g.radius + h
        c = g.center

        def inside(x):
            d = np.hypot(*(x - c).T)
            clear = [np.hypot(*(x - h).T) >= r for h, r in self.holes]
            return (d >= g.radius) & (d < extent) & np.all(clear, axis=0)
        box = (c[0] - extent, c[0] + extent, c[1] - extent, c[1] + extent)
        return m.heterogeneity(self.ref_points[sel], u_near[sel], inside, box)

    def evaluate(self) -> dict:
        """metrics.json's content: the reference, every level's contracted and recovered state,
        the families' k and chi ratios; for the cycles program, `cycles` holds the same
        per-level metrics of cycles 2, 3, ... (against the same reference)."""
        load = self.doc["scene"]["load"]
        sweep = load.get("program") == "train_sweep"
        states = cycle_states(self.doc["states"], 1, "sweep" if sweep else None)
        levels = sorted(set(load["levels"]))
        reference = self.doc["states"][0]           # the virgin matrix, eps_r = 0
        ref = self._state(reference)
        out = {"run": str(self.dir), "seed": self.doc["scene"]["network"]["seed"],
               "regions": list(REGIONS), "r": self.r, "dr": m.DR} | self.around(states, ref)
        if len(self.centers) > 1:
            out["inclusions"] = [{"inclusion": k + 1, "center": self.centers[k]}
                                 | self.for_inclusion(k).around(states, ref)
                                 for k in range(1, len(self.centers))]
        if sweep:
            out["readout"] = self._readout(levels, ref)
        if load.get("program") == "cycles":
            out["cycles"] = [{"cycle": k, "levels": [
                self._level(cycle_states(self.doc["states"], k), level, ref)
                for level in levels]} for k in range(2, load["cycles"] + 1)]
        return out

    def around(self, states: list, ref: m.FiberState) -> dict:
        """The reference and every level's metrics around this inclusion, with k and chi
        ratios along the families."""
        reference = self.doc["states"][0]
        out = {"reference": self.describe(ref) | {"flagged": reference["flagged"]}
               | ({"between": self.between(ref, ref)} if self.band else {}),
               "levels": self._levels(states, sorted(set(self.doc["scene"]["load"]["levels"])),
                                      ref)}
        self._families(out)
        return out

    def _levels(self, states, levels, ref) -> list[dict]:
        """Every level's row, the levels dealt out over the ranks of self.comm (collective);
        a failure on any rank fails every rank, with its line."""
        comm = self.comm
        if comm is None or comm.size == 1:
            return [self._level(states, level, ref) for level in levels]
        try:
            mine, failure = {i: self._level(states, levels[i], ref)
                             for i in range(comm.rank, len(levels), comm.size)}, None
        except Exception as err:     # noqa: BLE001 - raised below, on every rank
            mine, failure = {}, err
        got = comm.allgather((mine, None if failure is None else str(failure)))
        if failure is not None:
            raise failure
        if any(line is not None for _, line in got):
            raise FenicsFiberError(next(line for _, line in got if line is not None))
        rows = {i: row for part, _ in got for i, row in part.items()}
        return [rows[i] for i in range(len(levels))]

    def between(self, st: m.FiberState, ref: m.FiberState) -> dict:
        """The matrix between each pair of inclusions ("1-2", ...) in the state: the order
        along the line of centres S_axis, the tension and compression fractions and the
        defects xi - xi_ref (total, L_f) in the band between their surfaces (half width the
        smaller radius), and the same in the control (the mirror bands beyond the two)."""
        g = self.geo
        chord, _ = st.chords(g)
        mid = g.X[g.seg_blocks].mean(axis=1)
        thr = m.force_threshold(st.N, *self.threshold)
        out = {}
        for i in range(len(self.centers)):
            for j in range(i + 1, len(self.centers)):
                a, b = self.centers[i], self.centers[j]
                ra, rb = self.radii[i], self.radii[j]
                axis = (b - a) / np.hypot(*(b - a))
                entry = {}
                for where, outside in (("band", False), ("control", True)):
                    sel = m.band_mask(mid, a, b, ra, rb, min(ra, rb), outside)
                    entry[where] = {
                        "segments": int(sel.sum()),
                        "S_axis": float(m.axis_order(chord[sel], axis).mean())
                        if sel.any() else None,
                        "tension_fraction": m.tension_fraction(st.N, g.seg_length, sel, thr),
                        "compression_fraction": m.tension_fraction(-st.N, g.seg_length, sel,
                                                                   thr),
                        "xi": float((st.xi - ref.xi)[sel].sum() / g.fiber_length)}
                out[f"{i + 1}-{j + 1}"] = entry
        return out

    def _level(self, states, level, ref) -> dict:
        contracted = [s for s in states if s["phase"] == "contraction"
                      and all_at(s, level, self.doc["scene"])
                      and s["level"] in (None, level)]
        recovery = [s for s in states if s["phase"] == "recovery"
                    and s["level"] is not None and abs(s["level"] - level) < 1e-9]
        row = {"level": level, "contracted": None, "recovered": None, "recovery_path": []}
        if not contracted:
            return row
        c_entry = contracted[-1]
        c_state = self._state(c_entry)
        xi1 = c_state.xi - ref.xi
        row["contracted"] = self.describe(c_state) | {
            "psi1": self.defects(xi1), "flagged": c_entry["flagged"]}
        if self.band:
            row["contracted"]["between"] = self.between(c_state, ref)
        if not recovery or not all_at(recovery[-1], 0.0):
            return row
        for s in recovery:
            st = self._state(s)
            f = self.force_fractions(st, (2.0,))
            row["recovery_path"].append({
                "eps_r": float(np.mean(inclusion_strains(s))), "flagged": s["flagged"],
                "dpsi_r": self.defects(st.xi - c_state.xi)["region_mean"][2.0],
                "tension_fraction": f["tension_fraction"][2.0],
                "compression_fraction": f["compression_fraction"][2.0]})
        r_entry, r_state = recovery[-1], st                  # the last state of the path
        u_perm = self._u_near(r_state)
        row["recovered"] = self.describe(r_state) | {
            "dpsi": self.defects(r_state.xi - c_state.xi),
            "psi2": self.defects(r_state.xi - ref.xi),
            "chi": {h: self.heterogeneity(u_perm, h) for h in REGIONS},
            "flagged": r_entry["flagged"]}
        if self.band:
            row["recovered"]["between"] = self.between(r_state, ref)
        return row

    def _readout(self, levels, ref) -> dict:
        """train_sweep: each training cycle's recovered state against the virgin matrix, and
        each sweep level's recovered state against the trained one (the read-out)."""
        states, n = self.doc["states"], self.doc["scene"]["load"]["cycles"]

        def recovered(cycle, stage, level):
            ends = [s for s in cycle_states(states, cycle, stage) if s["phase"] == "recovery"
                    and s["level"] == level and abs(s["eps_r"]) < 1e-9]
            return ends[-1] if ends else None
        train_level = self.doc["scene"]["load"]["train_level"]
        ends = [recovered(k, "train", train_level) for k in range(1, n + 1)]
        loaded = [None if e is None else self._state(e) for e in ends]
        out = {"training": [{"cycle": k + 1, "energy": e["energy"], "flagged": e["flagged"],
                             "xi": self.defects(st.xi - ref.xi)["region_total"]}
                            for k, (e, st) in enumerate(zip(ends, loaded)) if e is not None],
               "sweep": []}
        trained = loaded[-1]
        if trained is None:
            return out
        u_trained = self._u_near(trained)
        for level in levels:
            e = recovered(1, "sweep", level)
            if e is None:
                break
            st = self._state(e)
            du = self._u_near(st) - u_trained
            out["sweep"].append({
                "level": level, "flagged": e["flagged"], "energy": e["energy"],
                "xi": self.defects(st.xi - trained.xi)["region_total"],
                "max_displacement": float(np.abs(du).max()),
                "chi": {h: self.heterogeneity(du, h) for h in REGIONS}})
        return out

    def _families(self, out):
        """k along the contracted and the recovered families, chi / chi at the lowest level."""
        rows = out["levels"]
        for phase, key in (("contracted", "psi1"), ("recovered", "psi2")):
            have = [r for r in rows if r[phase] is not None]
            for h in REGIONS:
                Xi = [r[phase][key]["region_total"][h] for r in have]
                W = [r[phase]["W"][h] for r in have]
                k = m.incremental_stiffness(Xi, W, XI_FLOOR)
                for r, kv in zip(have, k):
                    r[phase].setdefault("k", {})[h] = kv
        have = [r for r in rows if r["recovered"] is not None]
        if have:
            for h in REGIONS:
                chi0 = have[0]["recovered"]["chi"][h]
                for r in have:
                    chi = r["recovered"]["chi"][h]
                    # a ratio of round-off is undefined, not a number
                    r["recovered"].setdefault("chi_normalised", {})[h] = (
                        chi / chi0 if chi0 > CHI_FLOOR and chi > CHI_FLOOR else None)


def evaluate_run(run_dir: Path, comm=None) -> dict | None:
    """Compute and write DIR/metrics.json (with `wall_s`, the seconds it took); returns it.
    On the ranks of `comm` (collective): the levels are shared out, rank 0 writes and returns
    it, the others return None."""
    path = Path(run_dir) / "metrics.json"
    writer = comm is None or comm.rank == 0
    if writer:
        path.unlink(missing_ok=True)      # never leave stale metrics beside changed states
    t0 = time.perf_counter()
    doc = RunMetrics(run_dir, comm).evaluate()
    return write_json(path, doc | {"wall_s": time.perf_counter() - t0}) if writer else None
