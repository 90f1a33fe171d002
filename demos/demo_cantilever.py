"""
The cantilever against the exact elastica
=========================================

A clamped beam under a dead tip load, P L^2/EI = 10, solved by certified continuation and
compared at every accepted load step with the exact extensible Reissner elastica
(``fenics_fiber.verification.elastica``, a shooting solution). Lengths in units of the
beam length L.
"""
# %%
# The scene is ``scenes/cantilever.toml`` with the load and the bending stiffness changed:
# EI/(EA L^2) = 1e-4, where axial and shear strain shift the tip by about 1e-3.
from pathlib import Path

import matplotlib.pyplot as plt

import fenics_fiber as ff
from fenics_fiber.verification import elastica

ROOT = Path(ff.__file__).resolve().parents[1]      # the repository: scenes/, out/
ALPHA = 10.0
scene = ff.load_scene(ROOT / "scenes/cantilever.toml",
                      {"load.alpha": ALPHA, "material.EI": 1e-4, "output.xdmf": False})
run = ff.run(scene, ROOT / "out/demos/cantilever")
print(run)

# %%
# Every state carries its certificate. The state's ``load`` is the fraction of the final
# load, so P L^2/EI = load x 10 there. The exact tip of each (a shooting solution, about a
# second each):
loads = [s.load * ALPHA for s in run.states]
exact = [elastica.cantilever_tip(a, EI=1e-4) for a in loads]
worst = 0.0
for s, a, e in zip(run.states, loads, exact):
    error = max(abs(s.record["tip"][k] - e[k]) for k in ("u_x", "u_y", "theta"))
    worst = max(worst, error)
    print(f"PL^2/EI = {a:6.3f}  tip u_y = {s.record['tip']['u_y']:+.6f}  exact "
          f"{e['u_y']:+.6f}  |error| {error:.1e}  certified {s.certified}")
print(f"largest tip error over the path: {worst:.1e} (8 elements)")

# %%
# The tip's path beside the elastica.
fig, ax = plt.subplots(figsize=(5, 3.5))
for key, mark in (("u_y", "o"), ("u_x", "s")):
    ax.plot(loads, [-e[key] for e in exact], "-", label=f"exact elastica, -{key}")
    ax.plot(loads, [-s.record["tip"][key] for s in run.states], mark, mfc="none",
            label=f"fenics_fiber, -{key}")
ax.set_xlabel("P L^2 / EI")
ax.set_ylabel("tip displacement / L")
ax.legend(fontsize=8)
fig.tight_layout()
