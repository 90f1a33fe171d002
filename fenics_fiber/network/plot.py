"""Matplotlib pictures (Agg backend, PNG)."""
from __future__ import annotations

from pathlib import Path


def network_png(net, path: Path, title: str = ""):
    """The network (grey segments), the inclusion (disk) and its attachment nodes (red)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    ax.add_collection(LineCollection(net.nodes[net.segments], colors="0.35", linewidths=0.5))
    for c, R in zip(net.inclusion_centers(), net.inclusion_radii()):
        ax.add_patch(plt.Circle(c, R, color="tab:blue", alpha=0.35, lw=0))
    a = net.nodes[net.attachment]
    ax.plot(a[:, 0], a[:, 1], "o", color="tab:red", ms=3, label="attachment nodes")
    h = 0.5 * net.domain_size
    ax.set_xlim(-h, h)
    ax.set_ylim(-h, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x / L_f")
    ax.set_ylabel("y / L_f")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
