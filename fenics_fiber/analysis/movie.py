"""A network run as a movie: the contraction up to a level and the recovery from it, one
frame per saved state, as an animated GIF (matplotlib, Agg, and Pillow: no display and no VTK).

Fibers are drawn deformed (each P2 cell as its two halves), coloured by their axial force
(segment average of EA eps, in units of EA; blue compression, red tension, one symmetric scale
for every frame, linear within 1e-3 of the largest force and logarithmic beyond); each
inclusion is drawn at its current radius (1 - its strain) D/2; the corner says the branch,
eps_r and whether the state is certified; the footer names the solver and settings.
Lengths in L_f, the window centred on the first inclusion."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import SymLogNorm  # noqa: E402

from fenics_fiber.analysis.provenance import settings_text  # noqa: E402
from fenics_fiber.errors import FenicsFiberError  # noqa: E402
from fenics_fiber.io.run_files import Run, State  # noqa: E402
from fenics_fiber.scene_schema import LEVEL_DECIMALS  # noqa: E402


class MovieError(FenicsFiberError):
    """A run that cannot be made into a movie (a beam run, no recovery from the level)."""


def movie_states(run: Run, level: float | None = None) -> tuple[float, list[State]]:
    """The level (default: the highest recovered one) and the frames' states: the contraction
    up to that level, then its recovery, in the order they were computed."""
    recovered = sorted({s.level for s in run.states if s.phase == "recovery"})
    if not run.is_network or not recovered:
        raise MovieError(f"{run.directory}: no recovery to show (a movie needs a network run "
                         "of the contraction_recovery program)")
    if level is None:
        level = recovered[-1]
    match = [lv for lv in recovered if round(lv, LEVEL_DECIMALS) == round(level, LEVEL_DECIMALS)]
    if not match:
        raise MovieError(f"{run.directory}: no recovery from level {level:g}; the run "
                         f"recovered from {', '.join(f'{lv:g}' for lv in recovered)}")
    level = match[0]
    contraction = [s for s in run.states if s.phase == "contraction"
                   and s.record["eps_r"] <= level + 1e-12]
    recovery = [s for s in run.states if s.phase == "recovery" and s.level == level]
    return level, contraction + recovery


def footer(doc: dict) -> str:
    """The provenance line of a movie: versions, solver path and settings, the network."""
    s, v = doc["scene"], doc["versions"]
    return (f"fenics_fiber {v['fenics_fiber']}, dolfinx {v['dolfinx']}; {settings_text(s)}; "
            f"seed {s['network']['seed']}")


def write_movie(run: Run, out: str | Path | None = None, *, level: float | None = None,
                fps: int = 8, window: float = 5.0) -> Path:
    """Write the movie of a finished network run, read and verified (default
    RUN/movie_<level>.gif); returns its path. window: half the side of the square shown [L_f]."""
    if fps < 1 or not window > 0:
        raise MovieError("movie: --fps must be at least 1" if fps < 1 else
                         "movie: --window must be > 0")
    level, states = movie_states(run, level)
    out = Path(out) if out else run.directory / f"movie_{level:.2f}.gif"
    inc = run.document["scene"]["inclusion"]
    centers = np.array(inc["centers"], dtype=float)
    radii = 0.5 * np.array(inc.get("diameters") or [inc["diameter"]] * len(centers))
    fields = [run.fields(s) for s in states]
    x, cells = fields[0]["x"], fields[0]["cells"]
    halves = np.concatenate([cells[:, [0, 2]], cells[:, [2, 1]]])   # P2: ends, then midpoint
    near = np.all(np.abs(x[halves].mean(axis=1) - centers[0]) < window + 1.0, axis=1)
    halves = halves[near]
    force = [np.concatenate([f["axial_force"]] * 2)[near] for f in fields]
    scale = max(max(np.abs(f).max() for f in force), 1e-300)

    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=100)
    fig.subplots_adjust(left=0.1, right=0.95, top=0.93, bottom=0.12)
    # forces span decades: linear within 1e-3 of the largest, logarithmic beyond
    lines = LineCollection([], cmap="coolwarm", linewidths=1.2, norm=SymLogNorm(
        scale * 1e-3, vmin=-scale, vmax=scale, base=10))
    ax.add_collection(lines)
    disks = [ax.add_patch(plt.Circle(c, r, color="0.6", alpha=0.6, lw=0))
             for c, r in zip(centers, radii)]
    label = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=9,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
    ax.set_xlim(centers[0][0] - window, centers[0][0] + window)
    ax.set_ylim(centers[0][1] - window, centers[0][1] + window)
    ax.set_aspect("equal")
    ax.set_xlabel("x [L_f]")
    ax.set_ylabel("y [L_f]")
    ax.set_title(f"{run.directory.name}: contraction to {level:g} and recovery", fontsize=10)
    fig.colorbar(lines, ax=ax, shrink=0.8, label="axial force [EA]")
    fig.text(0.01, 0.01, footer(run.document), fontsize=5, wrap=True)

    def draw(k: int):
        s, f = states[k], fields[k]
        lines.set_segments(x[halves] + f["u"][halves])
        lines.set_array(force[k])
        strains = s.record.get("inclusion_strains", [s.record["eps_r"]] * len(centers))
        for disk, r, e in zip(disks, radii, strains):
            disk.set_radius(r * (1.0 - e))
        branch = "contraction" if s.phase == "contraction" else f"recovery from {level:g}"
        label.set_text(f"{branch}\neps_r = {s.record['eps_r']:.3f}\n"
                       f"{'certified' if s.certified else 'NOT certified'}")
        return [lines, label, *disks]

    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.stem}.{os.getpid()}.gif")     # renamed when complete
    FuncAnimation(fig, draw, frames=len(states), blit=False).save(
        partial, writer=PillowWriter(fps=fps))
    plt.close(fig)
    partial.replace(out)
    return out
