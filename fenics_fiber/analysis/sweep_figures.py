"""A sweep's figures (DIR/sweep.json and its variants' study.json), drawn without re-solving.

One figure per varied key and memory metric of the recovered state, 2 L_f around the
inclusion: the metric (mean over seeds, error bars the standard error) against the key's
values, one line per strain level (viridis, as the study figures), and with several keys
varied one line per combination of the other keys' values (marker and legend). Written as
DIR/figures/sweep_<metric>_vs_<key>.png and .pdf; the footer names the solver and settings
(of the first variant's study) and the varied keys.
"""
from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fenics_fiber.analysis.figures import Study as DrawnStudy  # noqa: E402
from fenics_fiber.io.results import lookup  # noqa: E402
from fenics_fiber.io.study_files import Sweep  # noqa: E402

METRICS = (("recovered.psi2.region_total.2.0", "xi", "$\\xi$ / $L_f$ (recovered, 2 $L_f$)"),
           ("recovered.rho.2.0", "rho", "$\\rho/\\rho_{ref}$ (recovered, 2 $L_f$)"),
           ("recovered.chi.2.0", "chi", "$\\chi$ (recovered, 2 $L_f$)"),
           ("recovered.k.2.0", "k", "$k$ (recovered, 2 $L_f$)"))
MARKERS = "osD^v<>p*h"


def _positions(values: list) -> tuple[np.ndarray, list | None]:
    """x positions of a key's values: the numbers themselves, or 0, 1, ... with the values
    as tick labels (booleans, strings, lists)."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=float), None
    return np.arange(len(values), dtype=float), [str(v) for v in values]


def _series(sweep: Sweep, key: str, path: str) -> dict:
    """{(other keys' values, level): [(key value, mean, sem), ...]} over every variant."""
    out = {}
    for name in sweep.variants:
        values = sweep.values(name)
        others = tuple((k, str(v)) for k, v in values.items() if k != key)
        entry = next(v for v in sweep.document["variants"] if v["name"] == name)
        for lv in entry["levels"]:
            node = lookup(lv, path)
            if node is None or node.get("mean") is None:
                continue
            out.setdefault((others, lv["level"]), []).append(
                (values[key], node["mean"], node.get("sem")))
    return out


def draw_sweep(sweep_dir: Path) -> list[Path]:
    """Every figure of a sweep directory into DIR/figures (PNG + PDF); returns the files."""
    sweep = Sweep(sweep_dir)
    first = DrawnStudy(sweep.directory / sweep.variants[0])
    levels = sorted({lv["level"] for v in sweep.document["variants"] for lv in v["levels"]})
    norm = plt.Normalize(0.0, max(max(levels, default=0.0), 1e-9))
    varied = "; ".join(f"{v['key']} = {v['values']}" for v in sweep.document["vary"])
    written = []
    for vary in sweep.document["vary"]:
        key, values = vary["key"], vary["values"]
        xs, ticks = _positions(values)
        where = {_key(v): x for v, x in zip(values, xs)}
        for path, short, label in METRICS:
            series = _series(sweep, key, path)
            if not series:
                continue
            combos = sorted({others for others, _ in series})
            fig, ax = plt.subplots(figsize=(4.6, 3.4))
            for (others, level), points in sorted(series.items()):
                points.sort(key=lambda p: where[_key(p[0])])
                x = [where[_key(p[0])] for p in points]
                y = [p[1] for p in points]
                err = [np.nan if p[2] is None else p[2] for p in points]
                marker = MARKERS[combos.index(others) % len(MARKERS)]
                ax.errorbar(x, y, yerr=err, fmt=f"-{marker}", color=plt.cm.viridis(norm(level)),
                            ms=4, capsize=2, lw=0.8,
                            label=(", ".join(f"{k.rsplit('.', 1)[-1]} {v}" for k, v in others)
                                   if others and level == levels[-1] else None))
            if ticks is not None:
                ax.set_xticks(xs, ticks)
            ax.set_xlabel(key)
            ax.set_ylabel(label)
            ax.set_title(f"{short} against {key.rsplit('.', 1)[-1]} (lines: levels)", fontsize=9)
            if len(combos) > 1:
                ax.legend(fontsize=6)
            sm = plt.cm.ScalarMappable(norm=norm, cmap="viridis")
            fig.colorbar(sm, ax=ax, label="$\\epsilon_r$")
            fig.text(0.01, 0.005, textwrap.fill(f"sweep of {varied}; the rest as in variant "
                                               f"{sweep.variants[0]}: {first.footer()}", 130),
                     fontsize=4.5, color="0.35", va="bottom")
            fig.tight_layout(rect=(0, 0.08, 1, 1))
            out = sweep.directory / "figures"
            out.mkdir(exist_ok=True)
            for ext in ("png", "pdf"):
                target = out / f"sweep_{short}_vs_{key}.{ext}"
                fig.savefig(target, dpi=150)
                written.append(target)
            plt.close(fig)
    return written


def _key(value) -> str:
    """A varied value as a dictionary key (lists are not hashable)."""
    return repr(value)
