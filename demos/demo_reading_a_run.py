"""
Reading a run in Python and plotting it
=======================================

A finished run directory read back with ``ff.open_run``: every file is checked against its
checksum first. Its states are typed records; ``run.fields(state)`` gives numpy arrays of
the reference points, the cells, the displacement u, the rotation theta and the axial force
per cell. Lengths in L_f, forces in EA.
"""
# %%
# The run of the network demo (run here if it is not on disk yet; a rerun reuses it).
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection

import fenics_fiber as ff

ROOT = Path(ff.__file__).resolve().parents[1]      # the repository: scenes/, out/
out = ROOT / "out/demos/network"
scene = ff.load_scene(ROOT / "scenes/paper.toml", {"network.domain_size": 8,
                                                   "load.levels": [0.2, 0.4],
                                                   "output.xdmf": False})
ff.run(scene, out)
run = ff.open_run(out)
state = max((s for s in run.states if s.phase == "contraction"), key=lambda s: s.load)
print(state.index, state.phase, state.record["eps_r"], state.certified)
fields = run.fields(state)
print({k: v.shape for k, v in fields.items()})

# %%
# The contracted network, deformed, each cell drawn as its two halves (P2 cells: the two
# end points, then the midpoint) and coloured by its axial force.
x, cells, u = fields["x"], fields["cells"], fields["u"]
halves = np.concatenate([cells[:, [0, 2]], cells[:, [2, 1]]])
force = np.concatenate([fields["axial_force"]] * 2)
limit = np.abs(force).max()
fig, ax = plt.subplots(figsize=(5.5, 4.5))
lines = LineCollection(x[halves] + u[halves], array=force, cmap="coolwarm",
                       norm=plt.Normalize(-limit, limit), linewidths=1.0)
ax.add_collection(lines)
ax.add_patch(plt.Circle((0, 0), 1 - state.record["eps_r"], color="0.6"))
ax.set_xlim(-4, 4)
ax.set_ylim(-4, 4)
ax.set_aspect("equal")
fig.colorbar(lines, label="axial force [EA]")
ax.set_title(f"contracted to eps_r = {state.record['eps_r']:g}")

# %%
# The same run moving: ``ff.movie(out)`` (or ``fenics-fiber movie DIR``) writes an animated
# GIF of the contraction and a recovery; ``run.to_pyvista(state)`` gives a pyvista grid.
print(ff.movie(out).name)
