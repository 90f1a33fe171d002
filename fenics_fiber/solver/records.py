"""What the continuation records: each accepted state with its certificate (State), the
solver's counts and timings (Stats, summable over branches and invocations)."""
from __future__ import annotations

import copy
from dataclasses import dataclass, field


@dataclass
class State:
    """One accepted equilibrium with its certificate."""
    load: float
    energy: float                 # strain energy
    potential: float              # strain energy + energy terms - lam f_ref . w
    residual: float               # undamped static residual norm (free dofs)
    residual_scale: float         # norm of the internal force vector (reactions included)
    displacement_error_bound: float | None   # residual / |lowest eigenvalue| (serial)
    newton_correction: float | None          # max |K^-1 r|: estimated distance to equilibrium
    negative_eigenvalues: int | None
    min_eigenvalue: float | None
    iterations: int
    step: float
    how: str = "newton"           # initial | newton | proximal | branch_switch
    certified: bool = False       # Newton correction <= displacement_tol (else rel. residual)
    stable: bool | None = None
    extra: dict = field(default_factory=dict)   # scene observables (tip, apex, ...)

    def to_dict(self) -> dict:
        """The JSON record of the state (its fields and its observables)."""
        d = {k: v for k, v in self.__dict__.items() if k != "extra"}
        d.update(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "State":
        """The State of a to_dict() record (fields by name, the rest as extra)."""
        names = set(cls.__dataclass_fields__) - {"extra"}
        return cls(**{k: d[k] for k in names if k in d},
                   extra={k: v for k, v in d.items() if k not in names})


@dataclass
class Stats:
    """Counts and timings of a solver (per branch, summable over branches and invocations)."""
    steps: int = 0
    newton_iterations: int = 0
    cutbacks: int = 0
    failed_solves: int = 0
    proximal_activations: int = 0
    proximal_iterations: int = 0
    branch_switches: int = 0
    critical_points: list = field(default_factory=list)
    events: list = field(default_factory=list)
    timing: dict = field(default_factory=lambda: {
        "newton": 0.0, "newton.residual": 0.0, "newton.jacobian": 0.0, "certificate": 0.0,
        "critical_search": 0.0, "events": 0.0})

    def summary(self, dofs: int) -> dict:
        """The results document's `solver` entry."""
        return dict(self.__dict__) | {"dofs": dofs}

    def snapshot(self) -> "Stats":
        """A copy of the counts now (for Stats.since)."""
        return Stats(**copy.deepcopy(self.__dict__))

    def since(self, earlier: "Stats") -> "Stats":
        """What was counted after `earlier` (a snapshot of these stats)."""
        return Stats(**{k: _difference(v, getattr(earlier, k))
                        for k, v in self.__dict__.items()})

    def to_dict(self) -> dict:
        """The JSON record of the counts."""
        return copy.deepcopy(self.__dict__)

    @classmethod
    def total(cls, parts: list[dict]) -> "Stats":
        """The sum of Stats.to_dict() records (counts added, lists joined, timing added)."""
        out = cls()
        for part in parts:
            for k, v in part.items():
                setattr(out, k, _sum(getattr(out, k), v))
        return out


def _difference(now, before):
    if isinstance(now, dict):
        return {k: now[k] - before.get(k, 0.0) for k in now}
    if isinstance(now, list):
        return copy.deepcopy(now[len(before):])
    return now - before


def _sum(a, b):
    if isinstance(a, dict):
        return {k: a.get(k, 0.0) + b.get(k, 0.0) for k in a.keys() | b.keys()}
    if isinstance(a, list):
        return a + copy.deepcopy(b)
    return a + b


class ContinuationError(RuntimeError):
    """The solver could not pass a load level; the last converged state is kept."""

    def __init__(self, message: str, load: float, last_load: float):
        super().__init__(message)
        self.load = load
        self.last_load = last_load

    def to_dict(self) -> dict:
        """The `error` entry of a results document or branch record."""
        return {"message": str(self), "load": self.load, "last_converged_load": self.last_load}
