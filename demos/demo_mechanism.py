"""
A mechanism: cross-links that form on contact
=============================================

With ``mechanisms.formation`` on, a stiff weld forms where two fibers not joined through a
node are pushed closer than the capture distance (here 0.01 L_f); the links stay when the
inclusion recovers. The same small network as the network demo, contracted to 40% and
recovered, elastic and with formation, side by side. Lengths in L_f, energies in EA L_f.
"""
# %%
from pathlib import Path

import fenics_fiber as ff

ROOT = Path(ff.__file__).resolve().parents[1]      # the repository: scenes/, out/
base = ff.load_scene(ROOT / "scenes/paper.toml", {"network.domain_size": 8,
                                                  "load.levels": [0.4],
                                                  "output.xdmf": False})
formation = base.replace(**{"mechanisms.formation.enabled": True,
                            "mechanisms.formation.capture_distance": 0.01})
runs = {"elastic": ff.run(base, ROOT / "out/demos/mechanism-elastic"),
        "formation": ff.run(formation, ROOT / "out/demos/mechanism-formation")}

# %%
# The recovered state of each: the elastic network returns to the reference, the network
# with links keeps a certified residue.
for name, run in runs.items():
    end = run.states[-1]
    links = end.record.get("links", 0)
    print(f"{name:9s}: recovered energy {end.energy:.2e} EA L_f, max |u| "
          f"{end.record['max_displacement']:.2e} L_f, links {links}, certified {end.certified}")
