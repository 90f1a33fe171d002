"""The record of one branch of a network program (DIR/branches/NAME.json; docs/results.md).

A branch is one path: the contraction, the recovery from one level, or one dynamic ramp and
hold. Its record is the same dataclass however the branch ended; fields that a path does not
have stay None and are left out of the JSON.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

from fenics_fiber.solver.records import Stats

STATUSES = ("partial", "complete", "failed", "not_started")


@dataclass
class BranchRecord:
    """One branch's record (docs/results.md, "branch record")."""
    name: str                        # contraction | recovery_<level> | dynamic_<phase>_<level>
    #                                  | cycle<k>_<phase>_<level>
    phase: str                       # contraction | recovery
    level: float | None              # the level a recovery starts from or a ramp goes to
    status: str                      # one of STATUSES
    states: list = field(default_factory=list)       # State.to_dict() records, in order
    error: dict | None = None        # ContinuationError.to_dict() (or {"message"})
    start_hash: str | None = None    # SHA-256 of the start state's dof vector
    wall_s: float = 0.0              # wall time of the work kept, summed over invocations
    solver: dict = field(default_factory=lambda: Stats().to_dict())   # counts of this branch
    marks_done: list | None = None   # static: per load mark {load, n_states, solver, wall_s}
    perturbation_return: float | None = None          # recoveries (docs/model.md section 6)
    static_resolve: dict | None = None                # dynamic: the end state re-solved
    time: float | None = None        # dynamic: time at the end of the hold, s
    kinetic_energy: float | None = None               # dynamic: at the end of the hold
    cycle: int | None = None         # load programs: the cycle of the branch (docs/results.md)
    stage: str | None = None         # train_sweep: train | sweep

    def to_dict(self) -> dict:
        """The JSON record: every field that is set, plus the path's eigenvalue summary and
        the events (from the solver counts). Its values are this record's own (not copies:
        a record is written at every mark, and a deep copy of all states so far at each
        made the writes quadratic in the states)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d = {k: v for k, v in d.items() if v is not None or k in ("level", "error", "start_hash")}
        d["events"] = self.solver.get("events", [])
        d["path"] = path_summary(self.states)
        return d


def path_summary(states: list) -> dict:
    """The lowest eigenvalue and the largest number of negative eigenvalues along a path."""
    return {"min_eigenvalue": min((s["min_eigenvalue"] for s in states
                                   if s["min_eigenvalue"] is not None), default=None),
            "max_negative_eigenvalues": max((s["negative_eigenvalues"] or 0 for s in states),
                                            default=0)}
