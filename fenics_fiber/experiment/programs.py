"""The load programs of a network run (`run_program` picks the scene's): the contraction and
its recoveries, and beyond them (load.program) `cycles` and `train_sweep`. Each is a sequence
of branches of a `ProgramHost` (a NetworkProgram), every branch starting from the saved end
state of the one before it.

- cycles: after the contraction_recovery program, per level, cycles 2 .. load.cycles each
  contract from the previous recovered state to the level and recover to eps_r = 0
  (branches cycle<k>_contraction_<level>, cycle<k>_recovery_<level>; states carry `cycle`).
- train_sweep: load.cycles training cycles to load.train_level from the virgin matrix
  (train<k>_contraction, train<k>_recovery; states carry stage "train" and `cycle`), then a
  sweep through load.levels in rising order, each contracted from the previous recovered
  state and recovered (sweep_contraction_<level>, sweep_recovery_<level>; stage "sweep").
- several inclusions one after the other (load.contract_order, load.recover_order): the
  contraction moves the first inclusion of the order through every level; per level, each
  next inclusion contracts to the level while the ones before it hold theirs
  (contraction_inclusion<i>_<level>, i counted from 1 in inclusion.centers); the recovery from
  a level starts where every inclusion is at the level and recovers them together
  (recovery_<level>) or one after the other (recovery_inclusion<i>_<level>). States carry
  `inclusion_strains`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from fenics_fiber.experiment.branch_store import MARK_TOL
from fenics_fiber.scene_schema import LEVEL_DECIMALS

if TYPE_CHECKING:
    from fenics_fiber.experiment.branch_store import BranchStore
    from fenics_fiber.model.network import NetworkModel
    from fenics_fiber.typed_scene import Scene

PROGRAM_TAGS = ("stage", "cycle")      # what a program's branches and states are tagged with


class ProgramHost(Protocol):
    """What a load program drives (experiment.network_program.NetworkProgram): the scene, its
    sorted levels, the branch store, the model, and its branches."""
    scene: Scene
    levels: list[float]
    store: BranchStore
    model: NetworkModel

    def branch(self, name: str, phase: str, level, start_state: dict, start: float,
               marks: list, tags: dict | None = None) -> dict:
        """Run, resume or reuse one branch; its record."""

    def contract(self) -> dict:
        """The contraction through every level; its record."""

    def recover(self, level: float, contraction: dict) -> dict:
        """The recovery from `level` of the contraction `contraction`; its record."""

    def virgin_state(self) -> dict:
        """The arrays of the undeformed matrix (a branch's start state)."""


def run_program(prog: ProgramHost) -> list[dict]:
    """The scene's load program (load.program, load.contract_order / recover_order); every
    branch record made, in order."""
    load = prog.scene.load
    if load.program == "train_sweep":
        return train_sweep(prog)
    if (load.contract_order, load.recover_order) != ("together", "together"):
        return ordered_inclusions(prog)
    contraction = prog.contract()
    records = [contraction] + [prog.recover(level, contraction) for level in prog.levels
                               if load.recovery]
    if load.program == "cycles":
        records += cycles(prog, records)
    return records


def program_tags(record: dict) -> dict:
    """The `stage` and `cycle` a branch record carries (none for contraction_recovery)."""
    return {k: record[k] for k in PROGRAM_TAGS if k in record}


def marks(start: float, end: float, every: float, levels=()) -> list[float]:
    """Load targets from start to end (either direction): every `every`, plus levels."""
    n = max(int(np.ceil(abs(end - start) / every - 1e-9)), 1)
    pts = set(np.round(np.linspace(start, end, n + 1)[1:], 12).tolist())
    lo, hi = min(start, end), max(start, end)
    pts |= {round(x, 12) for x in levels if lo < x <= hi}
    return sorted(pts, reverse=end < start)


def _cycle(prog: ProgramHost, names: tuple, level: float, start_state: dict, tags: dict) -> list:
    """Contract from `start_state` (at eps_r = 0) to `level` and recover; the records made
    (the recovery is left out when the contraction did not complete)."""
    every = prog.scene.load.record_every
    up = prog.branch(names[0], "contraction", level, start_state, 0.0,
                     marks(0.0, level, every), tags)
    if up["status"] != "complete":
        return [up]
    down = prog.branch(names[1], "recovery", level, prog.store.load_state(up["states"][-1]),
                       level, marks(level, 0.0, every), tags)
    return [up, down]


def cycles(prog: ProgramHost, first: list) -> list:
    """Cycles 2 .. load.cycles of each level, after the records `first` of cycle 1."""
    out = []
    for level in prog.levels:
        prev = next(r for r in first if r["phase"] == "recovery" and r["level"] == level)
        tag = f"{level:.{LEVEL_DECIMALS}f}"
        for k in range(2, prog.scene.load.cycles + 1):
            if prev["status"] != "complete":
                break
            made = _cycle(prog, (f"cycle{k}_contraction_{tag}", f"cycle{k}_recovery_{tag}"),
                          level, prog.store.load_state(prev["states"][-1]), {"cycle": k})
            out += made
            prev = made[-1]
    return out


def train_sweep(prog: ProgramHost) -> list:
    """The training cycles, then the sweep; every record made."""
    load = prog.scene.load
    state = prog.virgin_state()
    out = []
    steps = [((f"train{k}_contraction", f"train{k}_recovery"), load.train_level,
              {"stage": "train", "cycle": k}) for k in range(1, load.cycles + 1)]
    steps += [((f"sweep_contraction_{lv:.{LEVEL_DECIMALS}f}",
                f"sweep_recovery_{lv:.{LEVEL_DECIMALS}f}"), lv, {"stage": "sweep"})
              for lv in prog.levels]
    for names, level, tags in steps:
        made = _cycle(prog, names, level, state, tags)
        out += made
        if made[-1]["phase"] != "recovery" or made[-1]["status"] != "complete":
            break
        state = prog.store.load_state(made[-1]["states"][-1])
    return out


def _order(n: int, how: str) -> list[list[int]]:
    """The groups of inclusions that move together, in turn: one group of all (together), or
    one inclusion at a time in the listed or reversed order."""
    if how == "together":
        return [list(range(n))]
    return [[k] for k in (range(n) if how == "listed" else reversed(range(n)))]


def ordered_inclusions(prog: ProgramHost) -> list:
    """The contraction_recovery program with load.contract_order and load.recover_order;
    every record made."""
    load, model = prog.scene.load, prog.model
    n, every = len(model.centers), load.record_every
    up, down = _order(n, load.contract_order), _order(n, load.recover_order)
    model.drive(up[0])
    first = prog.contract()
    records = [first]
    for level in prog.levels:
        tag = f"{level:.{LEVEL_DECIMALS}f}"
        at = [s for s in first["states"] if abs(s["eps_r"] - level) < MARK_TOL]
        if not at:
            continue
        state, done = prog.store.load_state(at[-1]), list(up[0])
        for group in up[1:]:
            model.drive(group, [level if k in done else 0.0 for k in range(n)])
            rec = prog.branch(f"contraction_inclusion{group[0] + 1}_{tag}", "contraction", level,
                              state, 0.0, marks(0.0, level, every))
            records.append(rec)
            if rec["status"] != "complete":
                break
            state, done = prog.store.load_state(rec["states"][-1]), done + group
        if len(done) < n or not load.recovery:
            continue
        left = set(range(n))
        for group in down:
            model.drive(group, [level if k in left else 0.0 for k in range(n)])
            name = (f"recovery_{tag}" if len(group) == n
                    else f"recovery_inclusion{group[0] + 1}_{tag}")
            rec = prog.branch(name, "recovery", level, state, level, marks(level, 0.0, every))
            records.append(rec)
            if rec["status"] != "complete":
                break
            state, left = prog.store.load_state(rec["states"][-1]), left - set(group)
    model.drive(range(n))
    return records
