"""fenics_fiber: random fibrous matrices of geometrically exact beams around a contracting
inclusion, built on FEniCSx (dolfinx).

The Python interface (the command line is a thin layer over it):

    import fenics_fiber as ff
    scene = ff.load_scene("scenes/cantilever.toml", {"load.alpha": 3})
    r = ff.run(scene, "out/x")              # solves; a rerun resumes
    r.states[-1].energy                     # typed records of results.json
    ff.open_run("out/x")                    # the same run read back, verified
"""
from fenics_fiber.api import figures, load_scene, movie, run, study, sweep
from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.run_files import Run, State, open_run
from fenics_fiber.io.study_files import Study, Sweep, open_study, open_sweep
from fenics_fiber.typed_scene import Scene
from fenics_fiber.version import __version__

__all__ = ["FenicsFiberError", "Run", "Scene", "State", "Study", "Sweep", "figures",
           "load_scene", "movie", "open_run", "open_study", "open_sweep", "run", "study", "sweep",
           "__version__"]
