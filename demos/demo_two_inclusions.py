"""
Two inclusions
==============

Two rigid inclusions of diameter 2 L_f, 4.5 L_f apart, contract together to 30% and recover
(``scenes/two-inclusions.toml`` on a 12 L_f square). Every state records the net force the
matrix exerts on each fixed inclusion; they cancel, because the matrix is free. Lengths in
L_f, forces in EA.
"""
# %%
from pathlib import Path

import numpy as np

import fenics_fiber as ff

ROOT = Path(ff.__file__).resolve().parents[1]      # the repository: scenes/, out/
scene = ff.load_scene(ROOT / "scenes/two-inclusions.toml", {"network.domain_size": 12,
                                                            "load.levels": [0.3],
                                                            "output.xdmf": False})
run = ff.run(scene, ROOT / "out/demos/two-inclusions")
print(run)

# %%
# The contracted state: the forces on the two inclusions, and their sum.
contracted = max((s for s in run.states if s.phase == "contraction"), key=lambda s: s.load)
forces = np.array(contracted.record["inclusion_forces"])
print("net force on each inclusion [EA]:", forces.tolist())
print("their sum:", forces.sum(axis=0).tolist())

# %%
# The metrics around each inclusion and in the band between them (docs/metrics.md).
level = run.metrics["levels"][0]
for phase in ("contracted", "recovered"):
    band = level[phase]["between"]
    print(f"between the inclusions, {phase}:", band)
print("recovered energy:", f"{run.states[-1].energy:.1e}", "certified:",
      run.states[-1].certified)
