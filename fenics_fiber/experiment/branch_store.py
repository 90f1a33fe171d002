"""One run directory's branches: records, saved states, resume and reuse, all verified.

DIR/run.json names the scene identity the directory belongs to and lists every invocation.
DIR/branches/NAME.json is a branch's record, rewritten at every load mark it passes:
its states so far, and per mark (`marks_done`) how many states and which solver counts and
wall time had been reached there. DIR/states/NAME/<index>.npz holds state number <index> of
the branch (index = its position in the branch's states), its SHA-256 in the state record.

A branch resumes from the last mark it shares with the requested marks whose states all
verify: the continuation restarts its step control at every mark, so the path from there on
is the one an uninterrupted run takes (same states, same counts). Damaged or missing files
are named on the progress stream and recomputed from the last good mark, never used.
"""
from __future__ import annotations

import datetime
from dataclasses import dataclass
from pathlib import Path


from fenics_fiber.errors import FenicsFiberError
from fenics_fiber.io.files import (
    DamagedFile,
    load_arrays,
    read_json,
    save_arrays,
    verify,
    write_json,
)
from fenics_fiber.scene import differing_keys

RUN_FORMAT = "fenics_fiber.run/1"
BRANCH_FORMAT = "fenics_fiber.branch/1"
MARK_TOL = 1e-12        # loads closer than this are the same mark


class RunConflict(FenicsFiberError, RuntimeError):
    """The output directory holds another scene's run; str() is one line."""


@dataclass
class Resume:
    """Where a branch goes on: its kept states, the solver counts and wall time there."""
    states: list
    solver: dict
    wall_s: float
    marks_done: list
    complete: bool            # finished through every requested mark (nothing to compute)
    record: dict


class BranchStore:
    """The branch records and saved states of one run directory, and what of them may be reused."""
    def __init__(self, out: Path, identity: str, scene: dict, progress=print):
        self.out = Path(out)
        self.identity = identity
        self.scene = scene
        self.progress = progress
        self.invocation = None
        self.invocations = []

    # -- the directory -----------------------------------------------------------------
    def claim(self):
        """Refuse a directory of another scene; record this invocation in DIR/run.json."""
        path = self.out / "run.json"
        doc = None
        if path.exists():
            try:
                doc = read_json(path, "run record")
            except DamagedFile as err:
                self.progress(f"WARNING: {err}; each branch record is checked on its own")
        if doc is not None and doc.get("identity") != self.identity:
            keys = differing_keys(doc.get("scene", {}), self.scene)
            raise RunConflict(f"{self.out} holds the run of another scene (it differs in "
                              f"{', '.join(keys) or 'the network file'}); choose another --out "
                              "or delete that directory")
        self.invocations = doc["invocations"] if doc else []
        self.invocation = {"started": datetime.datetime.now(datetime.timezone.utc)
                           .isoformat(timespec="seconds"), "wall_s": None,
                           "computed": [], "resumed": [], "reused": []}
        self.invocations.append(self.invocation)
        self._write_run()
        for sub in ("branches", "states"):
            (self.out / sub).mkdir(exist_ok=True)

    def finish(self, wall_s: float):
        """Record this invocation's wall time in DIR/run.json."""
        self.invocation["wall_s"] = wall_s
        self._write_run()

    def _write_run(self):
        write_json(self.out / "run.json", {"format": RUN_FORMAT, "identity": self.identity,
                                           "scene": self.scene,
                                           "invocations": self.invocations})

    # -- states ------------------------------------------------------------------------
    def save_state(self, name: str, index: int, arrays: dict) -> dict:
        """Write state number `index` of branch `name`; returns its file entries."""
        rel = f"states/{name}/{index:05d}.npz"
        return {"state_file": rel, "state_sha256": save_arrays(self.out / rel, **arrays)}

    def load_state(self, entry: dict) -> dict:
        """The arrays of a recorded state, verified against its checksum."""
        return load_arrays(self.out / entry["state_file"], entry.get("state_sha256"), "state")

    # -- records -----------------------------------------------------------------------
    def write(self, record: dict):
        """Write a branch record (with this run's identity), compact: it is rewritten at
        every mark."""
        write_json(self.out / "branches" / f"{record['name']}.json",
                   {"format": BRANCH_FORMAT, "identity": self.identity, **record}, compact=True)

    def resume(self, name: str, marks: list, start_hash: str | None = None) -> Resume | None:
        """How much of branch `name` (with these marks, from the state of this content hash)
        is on disk and verified; None: compute it from its start."""
        path = self.out / "branches" / f"{name}.json"
        if not path.exists():
            return None
        try:
            rec = read_json(path, "branch record")
        except DamagedFile as err:
            self.progress(f"  WARNING: {err}; branch {name} is recomputed")
            return None
        if rec.get("format") != BRANCH_FORMAT or rec.get("identity") != self.identity:
            self.progress(f"  {name}: the record on disk is of another scene; recomputed")
            return None
        if rec.get("start_hash") != start_hash:
            self.progress(f"  {name}: its start state changed; recomputed")
            return None
        valid = self._valid_states(rec["states"])
        done = []
        for mark, entry in zip(marks, rec["marks_done"]):
            if abs(entry["load"] - mark) > MARK_TOL or entry["n_states"] > valid:
                break
            done.append(entry)
        if not done:
            return None
        last = done[-1]
        # every mark done is not yet finished: a run stopped between the last mark's record
        # and the final one (status "partial") still owes the branch's end (its
        # perturbation return, its status), so it is resumed at its last state
        complete = len(done) == len(marks) and rec.get("status") == "complete"
        return Resume(states=rec["states"][:last["n_states"]], solver=last["solver"],
                      wall_s=last["wall_s"], marks_done=done, complete=complete, record=rec)

    def _valid_states(self, states: list) -> int:
        """The number of leading states whose files verify (the first bad one is named)."""
        for i, s in enumerate(states):
            try:
                verify(self.out / s["state_file"], s.get("state_sha256"), "state")
            except DamagedFile as err:
                self.progress(f"  WARNING: {err}; recomputed from the last good mark")
                return i
        return len(states)
