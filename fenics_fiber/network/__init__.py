"""Fiber networks: the graph (graph), the generator (generate), the inclusion cut (cut),
statistics, network files, the gmsh/dolfinx mesh (mesh) and a picture (plot). The names
below are the package's public API: `from fenics_fiber import network; network.generate(p)`."""
from fenics_fiber.network.cut import cut_inclusion, scene_network
from fenics_fiber.network.generate import generate
from fenics_fiber.network.graph import Network, NetworkError
from fenics_fiber.network.statistics import statistics

__all__ = ["Network", "NetworkError", "cut_inclusion", "generate", "scene_network",
           "statistics"]
