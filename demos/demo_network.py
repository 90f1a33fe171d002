"""
A network's contraction and recovery
====================================

The paper's experiment on a small network: a rigid inclusion of diameter 2 L_f at the centre
of an 8 L_f square of random fibers contracts to 20% and 40% of its radius (the strain
eps_r), and from each level the network recovers to eps_r = 0. Every state is certified
(undamped residual, tangent inertia, lowest eigenvalue). Lengths in L_f, forces in EA.
"""
# %%
# ``scenes/paper.toml`` at a small size: the paper's scene is 23 L_f and 13 levels.
from pathlib import Path

import matplotlib.pyplot as plt

import fenics_fiber as ff

ROOT = Path(ff.__file__).resolve().parents[1]      # the repository: scenes/, out/
scene = ff.load_scene(ROOT / "scenes/paper.toml", {"network.domain_size": 8,
                                                   "load.levels": [0.2, 0.4],
                                                   "output.xdmf": False})
run = ff.run(scene, ROOT / "out/demos/network")       # a rerun reuses every finished branch
print(run)
print("certified states:", sum(s.certified for s in run.states), "of", len(run.states))

# %%
# The stored energy along the contraction and along each recovery. Every recovery ends at
# the reference: energy and displacement at round-off.
fig, ax = plt.subplots(figsize=(5, 3.5))
contraction = [s for s in run.states if s.phase == "contraction"]
ax.plot([s.record["eps_r"] for s in contraction], [s.energy for s in contraction], "k-",
        label="contraction")
for level in sorted({s.level for s in run.states if s.phase == "recovery"}):
    rec = [s for s in run.states if s.phase == "recovery" and s.level == level]
    ax.plot([s.record["eps_r"] for s in rec], [s.energy for s in rec], "o--", ms=3,
            label=f"recovery from {level:g}")
    end = rec[-1]
    print(f"recovered from {level:g}: energy {end.energy:.1e} EA L_f, max |u| "
          f"{end.record['max_displacement']:.1e} L_f, certified {end.certified}")
ax.set_xlabel("inclusion strain eps_r")
ax.set_ylabel("stored energy [EA L_f]")
ax.legend(fontsize=8)
fig.tight_layout()

# %%
# The memory metrics of the run (docs/metrics.md) are in ``run.metrics``: here the
# excess length xi within 2 L_f of the inclusion, contracted and recovered.
for lv in run.metrics["levels"]:
    xi_c = lv["contracted"]["psi1"]["region_total"]["2.0"]
    xi_r = lv["recovered"]["psi2"]["region_total"]["2.0"]
    print(f"level {lv['level']:g}: xi contracted {xi_c:.3e}, recovered {xi_r:.1e} L_f")
