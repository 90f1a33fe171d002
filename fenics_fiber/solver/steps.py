"""Load-step control of one continuation call, on its own (no dolfinx): FESTIM's `Stepsize`
idea for a load parameter.

A call goes from `start` to `end` (either direction); sizes are in load units and `total` =
|end - start|. The first step is min(1/steps, max_step) x total; a step is clamped to what is
left and to max_step x total; it is cut by `cut` after a failure while it stays >= min_step x
total, and grows by `grow` after a step that plain Newton took in at most `fast_iterations`
iterations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

DONE_TOL = 1e-14      # x total: the end counts as reached within this
SNAP_TOL = 1e-12      # x total: a remainder this small is taken with the step


@dataclass
class StepControl:
    """The load step of one continuation call (see the module doc)."""
    start: float
    end: float
    steps: int
    max_step: float
    min_step: float
    grow: float
    cut: float
    fast_iterations: int
    step: float = field(init=False)
    total: float = field(init=False)
    sign: float = field(init=False)
    _saved: float = field(init=False)

    def __post_init__(self):
        self.total = abs(self.end - self.start)
        self.sign = math.copysign(1.0, self.end - self.start)
        self.step = min(1.0 / self.steps, self.max_step) * self.total
        self._saved = self.step

    @classmethod
    def from_options(cls, opts, start: float, end: float) -> "StepControl":
        """From the scene's [solver] section (`Scene.solver`)."""
        return cls(start, end, opts.steps, opts.max_step, opts.min_step, opts.grow,
                   opts.cut, opts.fast_iterations)

    def done(self, lam: float) -> bool:
        """Whether lam has reached the end."""
        return self.sign * (self.end - lam) <= DONE_TOL * self.total

    def next_target(self, lam: float) -> float:
        """Clamp the step to what is left and to the largest step; the load to solve at."""
        left = abs(self.end - lam)
        self.step = min(self.step, left, self.max_step * self.total)
        return self.end if left - self.step <= SNAP_TOL * self.total else lam + \
            self.sign * self.step

    def can_cut(self) -> bool:
        """Whether a cut step would still be at least the smallest step."""
        return self.step * self.cut >= self.min_step * self.total

    def cut_back(self):
        """Cut the step after a failure."""
        self.step *= self.cut

    def retry_shorter(self, first: bool):
        """Cut a step that lost stability; the size before the first retry is kept."""
        if first:
            self._saved = self.step
        self.cut_back()

    def restore_after_switch(self):
        """After a branch switch the retries were for the old path: the earlier size again."""
        self.step = max(self.step, self._saved)

    def set(self, step: float):
        """Set the step (after a critical point moved the target)."""
        self.step = step

    def accepted(self, how: str, iterations: int):
        """Grow after a fast plain-Newton step."""
        if how == "newton" and iterations <= self.fast_iterations:
            self.step *= self.grow
