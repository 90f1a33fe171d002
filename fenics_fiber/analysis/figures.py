"""The paper's figures from a study directory (study.json, seed_N/), drawn without re-solving.

Each figure is written as DIR/figures/<name>.png and .pdf; <name> starts with the paper's
figure number (fig2c, figS1d, ...). Lines and points are coloured by eps_r (viridis, like the
paper's colour bars); error bars and bands are the standard error over seeds. Every figure's
footer names the solver path and settings, the versions, the seeds and how many reported
states failed their certificate. Fiber maps use the lowest completed seed.
"""
from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from fenics_fiber.analysis import metrics as m  # noqa: E402
from fenics_fiber.analysis.probes import recovered_probes  # noqa: E402
from fenics_fiber.analysis.provenance import settings_text  # noqa: E402
from fenics_fiber.analysis.run_metrics import (  # noqa: E402
    all_at,
    cycle_states,
    inclusion_strains,
)
from fenics_fiber.io.files import DamagedFile, load_arrays, read_json, verify  # noqa: E402
from fenics_fiber.io.results import lookup  # noqa: E402
from fenics_fiber.io.study_files import read_study  # noqa: E402

ROUND_OFF = 1e-9        # L_f: per-fiber defects below this are drawn as none (round-off)
H = tuple(str(h) for h in m.REGIONS)      # region keys of the metrics documents


def _arr(x):
    return np.array([np.nan if v is None else v for v in x], dtype=float)


class Study:
    """A study directory opened for drawing: its study.json (verified), radii, levels and
    colours."""
    def __init__(self, study_dir: Path):
        self.dir = Path(study_dir)
        self.doc = read_study(self.dir)
        self.r = _arr(self.doc["r"])
        self.levels = self.doc["levels"]
        self.eps = np.array([lv["level"] for lv in self.levels])
        self.norm = plt.Normalize(0.0, max(self.eps.max(), 1e-9))
        self.cmap = plt.get_cmap("viridis")

    def colour(self, eps):
        """The colour of strain level eps (viridis over 0..max level)."""
        return self.cmap(self.norm(eps))

    def get(self, lv, path: str, stat="mean"):
        """A study value by dotted path ('recovered.dpsi.profile'), or None."""
        node = lookup(lv, path)
        return None if node is None else node.get(stat)

    def footer(self) -> str:
        """The provenance line of every figure: versions, solver path and settings, seeds, flagged
        states."""
        d, prov = self.doc, self.doc["provenance"]
        s = d["scene"]
        first = next(iter(prov.values()), {})
        v = first.get("versions", {})
        flagged = sum(lv["recovered"]["flagged"]["count"] for lv in self.levels
                      if lv.get("recovered") and lv["recovered"].get("flagged")) + sum(
            lv["contracted"]["flagged"]["count"] for lv in self.levels
            if lv.get("contracted") and lv["contracted"].get("flagged"))
        return (f"fenics_fiber {v.get('fenics_fiber', '?')}, dolfinx {v.get('dolfinx', '?')}; "
                f"{settings_text(s)}; seeds {d['completed_seeds']}; flagged reported states: "
                f"{flagged}")

    def save(self, fig, name: str, written: list):
        """Write fig as DIR/figures/NAME.png and .pdf with the provenance footer; appends the
        paths to `written`."""
        for ax in fig.axes:
            ax.set_title(textwrap.fill(ax.get_title(), 60), fontsize=8)
        fig.text(0.01, 0.005, textwrap.fill(self.footer(), 130), fontsize=4.5, color="0.35",
                 va="bottom")
        fig.tight_layout(rect=(0, 0.06, 1, 1))
        out = self.dir / "figures"
        out.mkdir(exist_ok=True)
        for ext in ("png", "pdf"):
            fig.savefig(out / f"{name}.{ext}", dpi=150)
            written.append(out / f"{name}.{ext}")
        plt.close(fig)

    def colourbar(self, fig, ax, label="$\\epsilon_r$"):
        """A colour bar of eps_r beside ax."""
        sm = plt.cm.ScalarMappable(norm=self.norm, cmap=self.cmap)
        fig.colorbar(sm, ax=ax, label=label)


# ---------------------------------------------------------------------------- profiles
def _profiles(st: Study, path, ylabel, title, name, written, band=False, r_max=8.0,
              reference=None):
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    sel = st.r <= r_max
    for lv in st.levels:
        y = st.get(lv, path)
        if y is None:
            continue
        y = _arr(y)
        ax.plot(st.r[sel], y[sel], color=st.colour(lv["level"]), lw=1.2)
        if band:
            e = _arr(st.get(lv, path, "sem"))
            ax.fill_between(st.r[sel], (y - e)[sel], (y + e)[sel], color=st.colour(lv["level"]),
                            alpha=0.2, lw=0)
    if reference is not None:
        ax.plot(st.r[sel], reference[sel], "k--", lw=1, label="reference")
        ax.legend(fontsize=7)
    ax.set_xlabel("$r$ / $L_f$ (from the inclusion boundary, Lagrangian)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    st.colourbar(fig, ax)
    st.save(fig, name, written)


# ---------------------------------------------------------------------------- scalars vs eps
def _scalar(st: Study, lv, path):
    return st.get(lv, path), st.get(lv, path, "sem")


def _versus(st: Study, xpath, ypath, xlabel, ylabel, title, name, written, xs=None):
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    for lv in st.levels:
        y, ye = _scalar(st, lv, ypath)
        x, xe = (lv["level"], None) if xs is None else _scalar(st, lv, xpath)
        if x is None or y is None:
            continue
        ax.errorbar(x, y, yerr=ye, xerr=xe, fmt="o", color=st.colour(lv["level"]), ms=4,
                    capsize=2)
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    st.colourbar(fig, ax)
    st.save(fig, name, written)


def _recovery_path(st: Study, key, ylabel, title, name, written):
    lv = max((lv for lv in st.levels if lv["recovery_path"]), key=lambda lv: lv["level"],
             default=None)
    if lv is None:
        return
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    eps = np.array([p["eps_r"] for p in lv["recovery_path"]])
    y = _arr([p[key]["mean"] for p in lv["recovery_path"]])
    e = _arr([p[key]["sem"] for p in lv["recovery_path"]])
    ax.errorbar(eps, y, yerr=e, fmt="o-", color=st.colour(lv["level"]), ms=3, capsize=2)
    ax.invert_xaxis()
    ax.set_xlabel(f"$\\epsilon_r$ during recovery from {lv['level']:.0%}")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    st.save(fig, name, written)


# ---------------------------------------------------------------------------- fiber maps
def _cells(geo: m.FiberGeometry, w: np.ndarray):
    """Polyline of every cell in the state w (vertex, interior dofs in order, vertex)."""
    x = geo.X + w.reshape(-1, 3)[:, :2]
    pts = x[geo.cell_blocks]
    if pts.shape[1] == 3:
        pts = pts[:, [0, 2, 1]]
    return pts


def _map(st: Study, geo: m.FiberGeometry, entry, state: m.FiberState, values, colours_of,
         title, name, written, extent=4.0, note=""):
    """Fibers near the inclusions in the state, each coloured by colours_of(its value)."""
    pts = _cells(geo, state.w)
    centers, radii = geo.inclusion_centers(), geo.inclusion_radii()
    c = centers.mean(axis=0)
    lim = extent + radii.max() + np.abs(centers - c).max()
    keep = (np.abs(pts - c) < lim + 1).all(axis=(1, 2))
    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    colours = colours_of(values[geo.cell_segment])
    ax.add_collection(LineCollection(pts[keep], colors=colours[keep], linewidths=0.8))
    for ci, R, eps in zip(centers, radii, inclusion_strains(entry)):
        ax.add_patch(plt.Circle(ci, R * (1 - eps), color="0.85", zorder=0))
        ax.add_patch(plt.Circle(ci, R + 2.0, fill=False, ls="--", color="0.5", lw=0.6))
    ax.set_xlim(c[0] - lim, c[0] + lim)
    ax.set_ylim(c[1] - lim, c[1] + lim)
    ax.set_aspect("equal")
    ax.set_title(title + (f"\n{note}" if note else ""), fontsize=8)
    st.save(fig, name, written)


FORCE_COLOURS = np.array([(0.1, 0.35, 0.9, 1.0), (0.75, 0.75, 0.75, 1.0), (1.0, 0.55, 0.0, 1.0)])
ZONE_COLOURS = np.array([(0.6, 0.6, 0.6, 1), (0.85, 0.1, 0.75, 1), (0.95, 0.75, 0.0, 1)])


def _seed_files(st: Study):
    """The lowest seed's states, geometry and a state loader, every file verified first (a
    damaged seed is refused before anything is drawn)."""
    seed_dir = st.dir / f"seed_{st.doc['completed_seeds'][0]}"
    doc = read_json(seed_dir / "results.json", "results")
    if "files" not in doc:
        raise DamagedFile(seed_dir / "results.json", "not the results of a network run")
    geo = m.FiberGeometry.from_arrays(load_arrays(seed_dir / "fibers.npz",
                                                  doc["files"].get("fibers.npz"),
                                                  "fiber geometry"))

    def load(entry):
        return m.FiberState.from_arrays(load_arrays(seed_dir / entry["state_file"],
                                                    entry.get("state_sha256"), "state"))
    for entry in doc["states"]:
        verify(seed_dir / entry["state_file"], entry.get("state_sha256"), "state")
    return doc["states"], geo, load


def _maps(st: Study, written):
    """The fiber maps of the lowest seed: tension, zones, recovery defects."""
    seeds = st.doc["completed_seeds"]
    states, geo, load = _seed_files(st)
    states = cycle_states(states)
    top = max(st.eps)
    scene = st.doc["scene"]
    contracted = [s for s in states if s["phase"] == "contraction" and all_at(s, top, scene)]
    recovered = {}                  # level -> the last state of its recovery, if it reached 0
    for s in states:
        if s["phase"] == "recovery":
            recovered[s["level"]] = s
    recovered = {k: s for k, s in recovered.items() if all_at(s, 0.0)}
    thr = st.doc["scene"]["metrics"]

    def force_map(entry, state, title, name):
        """Tension orange, compression blue, below the stated threshold grey."""
        t = m.force_threshold(state.N, thr["tension_threshold"], thr["force_floor"])
        sign = np.where(state.N > t, 1, np.where(state.N < -t, -1, 0))
        _map(st, geo, entry, state, sign, lambda v: FORCE_COLOURS[v + 1], title, name,
             written, note=f"|N| threshold {t:.1e} EA")
    if contracted:
        entry = contracted[-1]
        state = load(entry)
        force_map(entry, state, f"Fig. 4d: seed {seeds[0]} contracted by {top:.0%}: tension "
                  "(orange), compression (blue)", "fig4d_tension_map")
        edges = m.bin_edges(8.0)
        S = m.binned_mean(m.order_parameter(*state.chords(geo), geo.center), geo.seg_r, edges)
        j = np.clip(np.digitize(geo.seg_r, edges) - 1, 0, len(S) - 1)
        zone = np.where(S[j] > 0.5, 2, np.where(S[j] > 0.15, 1, 0))
        _map(st, geo, entry, state, zone, lambda v: ZONE_COLOURS[v],
             f"Fig. 4a-b: seed {seeds[0]} at {top:.0%}: aligned (S > 0.5, yellow), interface "
             "(magenta), random (S <= 0.15, grey)", "fig4ab_zones", written)
    reds = plt.get_cmap("Reds")
    for lv_key in sorted({min(recovered), max(recovered)} if recovered else ()):
        rec = recovered[lv_key]
        at = [s for s in states if s["phase"] == "contraction"
              and all_at(s, lv_key, scene)]
        if not at:
            continue
        c_entry = at[-1]                    # as the metrics: the last state at the level
        state = load(rec)
        dxi = state.xi - load(c_entry).xi
        vmax = max(float(dxi.max()), ROUND_OFF)
        _map(st, geo, rec, state, dxi,
             lambda v: np.where((v > ROUND_OFF)[:, None], reds(np.clip(v / vmax, 0.15, 1)),
                                (0.85, 0.85, 0.85, 1.0)),
             f"Fig. 3f-g: seed {seeds[0]} recovered from {lv_key:.0%}: recovery defects "
             f"$\\Delta\\xi_f > 0$ in red", f"fig3fg_recovery_defects_{lv_key:.2f}", written,
             note=f"max $\\Delta\\xi_f$ = {dxi.max():.2e} $L_f$ (red scale to {vmax:.1e}; "
                  f"<= {ROUND_OFF:g} shown grey)")
        force_map(rec, state, f"Fig. 6e-f: seed {seeds[0]} recovered from {lv_key:.0%}: "
                  "tension (orange), compression (blue)", f"fig6ef_tension_map_{lv_key:.2f}")


def draw_all(study_dir: Path) -> list[Path]:
    """Draw every figure of a study directory into DIR/figures (PNG + PDF); returns the files
    written."""
    st = Study(study_dir)
    w: list[Path] = []
    _maps(st, w)              # first: it verifies the seed's files before anything is drawn
    ref_S = _arr(st.doc["reference"]["S"]["mean"]) if st.doc.get("reference") else None
    _profiles(st, "contracted.psi1.profile", "$\\psi_1$", "Fig. 2c: contraction defects",
              "fig2c_psi1", w)
    _profiles(st, "recovered.dpsi.profile", "$\\Delta\\psi$", "Fig. 3c: recovery defects",
              "fig3c_dpsi", w)
    _profiles(st, "recovered.psi2.profile", "$\\psi_2$", "Fig. 3d: permanent defects",
              "fig3d_psi2", w)
    _profiles(st, "contracted.dSdr", "$|dS/dr|\\,L_f$", "Fig. 4c: microstructural gradient",
              "fig4c_dSdr", w)
    _profiles(st, "contracted.psi1.profile", "$\\psi_1$ (± SE)", "Fig. S2a", "figS2a_psi1", w,
              band=True)
    _profiles(st, "recovered.dpsi.profile", "$\\Delta\\psi$ (± SE)", "Fig. S2b", "figS2b_dpsi",
              w, band=True)
    _profiles(st, "recovered.psi2.profile", "$\\psi_2$ (± SE)", "Fig. S2c", "figS2c_psi2", w,
              band=True)
    _profiles(st, "contracted.S", "$S$ (± SE)", "Fig. S3c: radial order", "figS3c_S", w,
              band=True, reference=ref_S)
    _profiles(st, "contracted.dSdr", "$|dS/dr|\\,L_f$ (± SE)", "Fig. S3d", "figS3d_dSdr", w,
              band=True)
    _recovery_path(st, "tension_fraction", "$L_{eff}/L_t$ (2 $L_f$)",
                   "Fig. 4i: tension fraction during recovery", "fig4i_tension_recovery", w)
    _recovery_path(st, "dpsi_r", "$\\Delta\\psi_r$ (2 $L_f$)",
                   "Fig. 4j: defects produced during recovery", "fig4j_dpsi_recovery", w)
    _versus(st, "contracted.dSdr_r.2.0", "recovered.dpsi.region_mean.2.0",
            "$|dS/dr|_r$ (contracted, 2 $L_f$)", "$\\Delta\\psi_r$ (recovered, 2 $L_f$)",
            "Fig. 5: gradient vs recovery defects", "fig5_gradient_vs_defects", w, xs=True)
    _versus(st, None, "recovered.psi2.region_total.2.0", "$\\epsilon_r$", "$\\xi$ / $L_f$",
            "Fig. 6b: permanent defects (2 $L_f$)", "fig6b_xi", w)
    _versus(st, None, "recovered.rho.2.0", "$\\epsilon_r$", "$\\rho/\\rho_{ref}$",
            "Fig. 6b: density after recovery (2 $L_f$)", "fig6b_rho", w)
    _versus(st, None, "recovered.chi_normalised.2.0", "$\\epsilon_r$", "$\\chi/\\chi_0$",
            "Fig. 6c: heterogeneity after recovery", "fig6c_chi", w)
    _versus(st, None, "recovered.k_normalised.2.0", "$\\epsilon_r$", "$k/k_{max}$",
            "Fig. 6d: incremental stiffness after recovery", "fig6d_k", w)
    _versus(st, "recovered.tension_fraction.2.0", "recovered.k_normalised.2.0",
            "$L_{eff}/L_t$ (recovered)", "$k/k_{max}$", "Fig. 6g", "fig6g_k_vs_tension", w,
            xs=True)
    _versus(st, "recovered.chi_normalised.2.0", "recovered.k_normalised.2.0", "$\\chi/\\chi_0$",
            "$k/k_{max}$", "Fig. 6h", "fig6h_k_vs_chi", w, xs=True)
    _versus(st, None, "contracted.rho.2.0", "$\\epsilon_r$", "$\\rho/\\rho_{ref}$ (contracted)",
            "Fig. S1c: densification", "figS1c_rho", w)
    _versus(st, None, "contracted.k_normalised.2.0", "$\\epsilon_r$", "$k/k_{max}$ (contracted)",
            "Fig. S1d: stiffness during contraction", "figS1d_k", w)
    _size_effect(st, w)
    _programs(st, w)
    _inclusions(st, w)
    _probe_stiffness(st, w)
    return w


def _probe_stiffness(st: Study, written):
    """The probe stiffness of the recovered matrix over the virgin one against the level:
    each seed (grey) and the mean ± SE over seeds (log scale). Drawn when the study probed
    the virgin and the recovered matrix."""
    groups = {p["at"] for p in st.doc.get("probes", [])}
    if not {"virgin", "recovered"} <= groups:
        return
    per_seed = recovered_probes(st.dir, st.doc["completed_seeds"])
    levels = sorted({lv for r in per_seed for lv in r["recovered"]})
    if not levels:                              # only probes of a cycle or a stage
        return
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    for r in per_seed:
        pts = sorted((lv, p["ratio"]) for lv, p in r["recovered"].items())
        ax.plot(*zip(*pts), "-", color="0.75", lw=0.7)
    ratios = [[r["recovered"][lv]["ratio"] for r in per_seed if lv in r["recovered"]]
              for lv in levels]
    sem = [np.std(x, ddof=1) / np.sqrt(len(x)) if len(x) > 1 else 0.0 for x in ratios]
    ax.errorbar(levels, [np.mean(x) for x in ratios], yerr=sem, fmt="o-", color="k", ms=3,
                capsize=2, label="mean ± SE")
    ax.set_yscale("log")
    ax.set_xlabel("$\\epsilon_r$ of the recovered level")
    ax.set_ylabel("$k_{rec} / k_{virgin}$ (probe strain "
                  f"{st.doc['scene']['probe']['strain']:g})")
    ax.set_title("Probe stiffness of the recovered matrix (grey: each network)", fontsize=9)
    ax.legend(fontsize=6)
    st.save(fig, "probe_stiffness_recovered", written)


def _inclusions(st: Study, written):
    """Several inclusions: xi in 2 L_f of each inclusion against the level, and the matrix
    between the first two (order along their line of centres, tension fraction) against the
    control bands beyond them."""
    if not st.doc.get("inclusions"):
        return
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    for k, levels in [(1, st.levels)] + [(i["inclusion"], i["levels"])
                                         for i in st.doc["inclusions"]]:
        for phase, key, ls in (("contracted", "psi1", "-"), ("recovered", "psi2", "--")):
            pts = [(lv["level"], *_scalar(st, lv, f"{phase}.{key}.region_total.2.0"))
                   for lv in levels if lv.get(phase)]
            ax.errorbar([p[0] for p in pts], [p[1] for p in pts],
                        yerr=[p[2] or 0 for p in pts], fmt="o" + ls, ms=3, capsize=2,
                        label=f"inclusion {k}, {phase}")
    ax.set_xlabel("$\\epsilon_r$")
    ax.set_ylabel("$\\xi$ / $L_f$ within 2 $L_f$ of the inclusion")
    ax.set_title("Several inclusions: defects around each", fontsize=9)
    ax.legend(fontsize=5)
    st.save(fig, "inclusions_xi", written)
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 3.2))
    for ax, key, label in ((axes[0], "S_axis", "$S$ along the line of centres"),
                           (axes[1], "tension_fraction", "tension fraction")):
        for phase, ls in (("contracted", "-"), ("recovered", "--")):
            for where, colour in (("band", "tab:orange"), ("control", "0.4")):
                path = f"{phase}.between.1-2.{where}.{key}"
                pts = [(lv["level"], *_scalar(st, lv, path)) for lv in st.levels
                       if lv.get(phase) and st.get(lv, path) is not None]
                ax.errorbar([p[0] for p in pts], [p[1] for p in pts],
                            yerr=[p[2] or 0 for p in pts], fmt="o" + ls, color=colour, ms=3,
                            capsize=2, label=f"{where}, {phase}")
        ax.set_xlabel("$\\epsilon_r$")
        ax.set_ylabel(label)
        ax.set_title("Between inclusions 1 and 2 (band) and beyond them (control)", fontsize=9)
        ax.legend(fontsize=5)
    st.save(fig, "between_band", written)


def _programs(st: Study, written):
    """The load programs' read-outs: xi after recovery per cycle (cycles), and the change
    from the trained state against the sweep level (train_sweep)."""
    d = st.doc
    if d.get("cycles"):
        fig, ax = plt.subplots(figsize=(4.2, 3.2))
        for k, levels in [(1, st.levels)] + [(c["cycle"], c["levels"]) for c in d["cycles"]]:
            pts = [(lv["level"], *_scalar(st, lv, "recovered.psi2.region_total.2.0"))
                   for lv in levels if lv.get("recovered")]
            ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] or 0 for p in pts],
                        fmt="o-", ms=3, capsize=2, label=f"cycle {k}")
        ax.set_xlabel("$\\epsilon_r$")
        ax.set_ylabel("$\\xi$ / $L_f$ after recovery (2 $L_f$)")
        ax.set_title("Cycles: permanent defects after each cycle", fontsize=9)
        ax.legend(fontsize=6)
        st.save(fig, "cycles_xi", written)
    if d.get("readout"):
        sweep = d["readout"]["sweep"]
        fig, axes = plt.subplots(1, 2, figsize=(7.5, 3.2))
        for ax, key, label in ((axes[0], "xi.2.0", "$\\xi$(recovered − trained) / $L_f$"),
                               (axes[1], "max_displacement",
                                "max $|u - u_{trained}|$ / $L_f$")):
            y = [st.get(e, key) for e in sweep]
            ax.errorbar([e["level"] for e in sweep], y, yerr=[st.get(e, key, "sem") or 0
                                                              for e in sweep],
                        fmt="o-", ms=3, capsize=2)
            ax.axvline(d["scene"]["load"]["train_level"], color="0.6", ls=":", lw=1)
            ax.set_xlabel("sweep level $\\epsilon_r$")
            ax.set_ylabel(label)
            ax.set_title("Train and sweep: read-out (dotted: trained level)", fontsize=9)
        st.save(fig, "train_sweep_readout", written)


def _size_effect(st: Study, written):
    """Fig. S6d-e: k vs xi and L_eff/L_t vs k for h = 2, 1, 0.5 L_f (recovered)."""
    for name, xp, yp, xl, yl in (
            ("figS6d_k_vs_xi", "recovered.psi2.region_total.{h}", "recovered.k_normalised.{h}",
             "$\\xi$ / $L_f$", "$k/k_{max}$"),
            ("figS6e_tension_vs_k", "recovered.k_normalised.{h}",
             "recovered.tension_fraction.{h}", "$k/k_{max}$", "$L_{eff}/L_t$")):
        fig, ax = plt.subplots(figsize=(4.2, 3.2))
        for h, marker in zip(H, "osd"):
            xy = [(st.get(lv, xp.format(h=h)), st.get(lv, yp.format(h=h)), lv["level"])
                  for lv in st.levels]
            xy = [p for p in xy if p[0] is not None and p[1] is not None]
            if xy:
                x, y, e = map(np.array, zip(*xy))
                ax.plot(x, y, "--", color="0.6", lw=0.6)
                ax.scatter(x, y, c=e, cmap=st.cmap, norm=st.norm, marker=marker,
                           label=f"h = {h} $L_f$")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title("Fig. S6" + name[5] + ": size effect", fontsize=9)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        st.colourbar(fig, ax)
        st.save(fig, name, written)
