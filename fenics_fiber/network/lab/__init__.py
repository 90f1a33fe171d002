"""The Notbohm lab's 2D simulated-annealing network generator, rule by rule as its code runs
(docs/networks.md): initial network, length optimisation, branch optimisation, in the lab's
units; then scaled to mean segment length L_f and cropped (fenics_fiber.network.convert).
The network's report carries the lab generator's own statistics after each stage
(`lab_stages`: init, round1-round5, branch)."""
from __future__ import annotations

import numpy as np

from fenics_fiber.network.convert import to_network
from fenics_fiber.network.graph import Network
from fenics_fiber.network.lab.branch import optimise_branches
from fenics_fiber.network.lab.initial import clean, link, place, repair, target_valencies
from fenics_fiber.network.lab.lengths import optimise_lengths
from fenics_fiber.network.lab.rules import LAB, Quirks
from fenics_fiber.network.lab.stages import stage_statistics
from fenics_fiber.network.lab.state import LabState


def lab_square(seed: int, size: float, candidates: int = 200,
               quirks: Quirks = LAB) -> tuple[np.ndarray, np.ndarray, dict]:
    """Nodes (lab units), fibers (rows as stored, repeats and all) and the stage report of
    the lab's square of side `size` for a seed (numpy Generator), linking among the
    `candidates` nearest nodes."""
    rng = np.random.default_rng(seed)
    X, n_edge = place(rng, size)
    made, forced = link(X, target_valencies(rng, len(X)), candidates, rng, quirks)
    kept = clean(made, quirks)
    added = repair(X, kept, quirks)
    s = LabState(X, kept + added, n_edge, size)
    stages = {"init": stage_statistics(s) | {
        "links_to_full_nodes": forced, "dropped_at_clean_up": len(made) - len(kept),
        "repair_fibers": len(added)}}

    def after_round(j, counts):
        stages[f"round{j + 1}"] = stage_statistics(s) | counts
    optimise_lengths(s, rng, quirks, after_round)
    stages["round5"]["stale_stored_rows"] = s.stale_rows()
    accepted = optimise_branches(s, rng, quirks)
    stages["branch"] = stage_statistics(s) | {"accepted_moves": accepted}
    return s.positions(), s.fibers(), stages


def lab_network(p, quirks: Quirks = LAB) -> Network:
    """An uncut network of the scene's [network] section by the lab's algorithm."""
    X, E, stages = lab_square(p.seed, p.lab_size, p.candidates, quirks)
    return to_network(X, E, p.domain_size, {"generator": "lab", "lab_size": p.lab_size,
                                            "lab_nodes": len(X), "lab_fibers": len(E),
                                            "lab_stages": stages})
