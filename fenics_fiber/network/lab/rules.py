"""The lab generator's parameters (the lab's shipped values, in its length units) and its
quirks: what its code does that a prose summary leaves out. Each quirk is on by default, as the
lab's code runs; switching one off (a private option, for the ablation in
benchmarks/lab_generator.py, not a scene key) gives the textbook reading of that rule."""
from __future__ import annotations

from dataclasses import dataclass, fields

RHO = 9.6                    # nodes per lab unit^2
L_FIBER = 0.1                # the length optimisation's target length, lab units
VALENCY_EDGES = (0.8, 0.9, 0.97)   # one uniform u: u < 0.8 -> 3, < 0.9 -> 4, < 0.97 -> 5, else 6
MAX_REDRAWS = 2001           # redraws of a full candidate before linking to it anyway
ROUNDS, PASSES = 5, 15
STEP_SIZES = (1.0, 0.775, 0.55, 0.325, 0.1)
SWAP_FRACTIONS = (0.30, 0.23, 0.16, 0.09, 0.02)
SKIP_FACTOR = 3.0            # swap-skip threshold: 3 (median stored length - l_fiber)^2
UPHILL_LIMIT, UPHILL_ABOVE = 1.2, 0.95   # an uphill move: new < 1.2 current and a uniform > 0.95
SWAP_WINDOW = (0.5, 2.0)     # swap candidates' distance to the node, x l_fiber (open interval)
BRANCH_PASSES, BRANCH_STEP, BRANCH_JITTER = 4, 0.15, 0.0015
BRANCH_STRAIGHT_WEIGHT = 8.0
BRANCH_UPHILL_LIMIT, BRANCH_UPHILL_PROBABILITY = 1.5, 0.01


@dataclass(frozen=True)
class Quirks:
    """The lab code's behaviours beyond its summary; True = as the lab's code runs."""
    link_without_check: bool = True      # linking may draw a node already linked (duplicates)
    reverse_pairs_dropped: bool = True   # a pair stored as i-j and j-i is dropped, both copies
    repair_duplicates: bool = True       # the degree repair links to the nearest, linked or not
    draw_per_pass: bool = True           # move or swap drawn once per pass (off: per node)
    swaps_in_step: bool = True           # the step factor counts accepted swaps as well as moves
    nodes_leave_square: bool = True      # moves are not kept inside the square
    candidates_in_index_order: bool = True   # swap candidates tried by index (off: at random)
    stored_end_order: bool = True        # rewiring follows the fibers' stored end order
    stale_partner: bool = True           # after a swap the candidate's fiber is not refreshed
    edge_nodes_rewire: bool = True       # edge nodes take part in swap and branch passes
    branch_by_position: bool = True      # the k-th non-straight step moves the k-th neighbour
    stale_second_ring: bool = True       # branch energies of the second ring are not refreshed

    @classmethod
    def names(cls) -> list[str]:
        """The quirks' names, in the order the code meets them."""
        return [f.name for f in fields(cls)]


LAB = Quirks()
