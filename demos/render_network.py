"""Demo: the paper's Fig. 3a-b-like picture — the network near the inclusion contracted by
eps_r and after recovery, fibers coloured by their excess length (buckling).

Reads RUN/xdmf/contraction.xdmf and RUN/xdmf/recovery_<level>.xdmf of a finished
run of scenes/paper.toml (runs one into RUN with fenics_fiber.run if it is missing) and writes
RUN/network_<level>.png. Usage: python demos/render_network.py RUN [--level 0.6]
"""
import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def panel(ax, data, t, title, window, vmax, radius):
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    u = dict(data["series"]["u"])[t][:, :2]
    xi = dict(data["series"]["excess_length"])[t].ravel()
    pos = data["x"] + u
    segs = pos[data["cells"]]
    mid = segs.mean(axis=1)
    near = np.all(np.abs(mid) < window, axis=1)
    ax.add_collection(LineCollection(segs[near], colors="0.75", linewidths=0.6))
    bent = near & (xi > 0.01 * vmax)
    lc = LineCollection(segs[bent], array=xi[bent], cmap="Reds", linewidths=1.6,
                        norm=plt.Normalize(0, vmax))
    ax.add_collection(lc)
    ax.add_patch(plt.Circle((0, 0), radius, color="tab:blue", alpha=0.3, lw=0))
    ax.set_xlim(-window, window)
    ax.set_ylim(-window, window)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    return lc


def render(run: Path, level: float, window: float = 4.0):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fenics_fiber.io.xdmf import read_xdmf
    c = read_xdmf(run / "xdmf" / "contraction.xdmf")
    r = read_xdmf(run / "xdmf" / f"recovery_{level:.4f}.xdmf")
    tc = min((t for t, _ in c["series"]["u"]), key=lambda t: abs(t - level))
    tr = r["series"]["u"][-1][0]
    vmax = max(dict(c["series"]["excess_length"])[tc].max(), 1e-12)
    fig, ax = plt.subplots(1, 2, figsize=(10, 5), dpi=120)
    lc = panel(ax[0], c, tc, f"contracted, eps_r = {tc:.2f}", window, vmax, 1 - tc)
    panel(ax[1], r, tr, f"recovered from {level:.2f} (eps_r = {tr:.2f})", window, vmax, 1.0)
    fig.colorbar(lc, ax=ax, label="excess length per fiber (L_f)", shrink=0.8)
    png = run / f"network_{level:.2f}.png"
    fig.savefig(png)
    plt.close(fig)
    return png


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="output directory of a network run")
    ap.add_argument("--level", type=float, default=0.6)
    args = ap.parse_args()
    run = Path(args.run)
    if not (run / "xdmf" / f"recovery_{args.level:.4f}.xdmf").exists():
        import fenics_fiber as ff
        ff.run(ff.load_scene(ROOT / "scenes" / "paper.toml", {"load.levels": [args.level]}),
               run, progress=print)
    print(f"wrote {render(run, args.level)}")


if __name__ == "__main__":
    from fenics_fiber.cli import report_errors
    sys.exit(report_errors(main, "render_network"))
