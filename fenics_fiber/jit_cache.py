"""Unfinished entries of the JIT cache, and their removal.

FFCx compiles a form or element into `<cache>/<module>.c` (created exclusively, so one process
compiles it) and marks it done with `<module>.c.cached`; a process that finds the `.c` without
the mark waits for it, and after the JIT timeout (10 s) fails with "JIT compilation timed out".
A process killed mid-compile (SIGKILL; FFCx cleans up after errors, not after interrupts)
leaves such an entry, and every later run that needs the module would fail. A compile takes
0.2-0.3 s here.

Inside a process an interrupt never cuts a compile: compat holds Ctrl-C, SIGTERM and alarms
while FFCx runs. Across processes, each fenics_fiber process holds a shared lock on
`<cache>/fenics_fiber.lock` for its life (`hold`). A process that finds no other holder knows
no fenics_fiber compile is in progress and removes every unfinished `.c`; beside other holders
it removes those older than STALE_S. Removing the `.c` of a compile that is in fact running
(another program's) costs at most a second compile of that module.
"""
from __future__ import annotations

import fcntl
import sys
import time
from pathlib import Path

STALE_S = 30.0          # an unfinished entry this old is stale even beside other processes
_held = {}              # cache directory -> the open lock file (held for the process's life)


def unfinished(cache: Path) -> list[Path]:
    """The cache's `.c` files that have no `.c.cached` mark."""
    return sorted(c for c in Path(cache).glob("libffcx_*.c")
                  if not c.with_suffix(".c.cached").exists())


def hold(cache: Path, say=None) -> list[Path]:
    """Take this process's shared lock on `cache` (once) and remove the unfinished entries
    that are stale; returns them. `say(line)` reports a removal (default: one line on
    stderr)."""
    cache = Path(cache)
    if cache in _held:
        return []
    try:
        cache.mkdir(parents=True, exist_ok=True)
        lock = open(cache / "fenics_fiber.lock", "a")
    except OSError:             # a read-only cache: nothing to clean, FFCx reports its own
        return []
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        alone = True
    except OSError:
        alone = False
    now = time.time()
    removed = []
    for c in unfinished(cache):
        try:
            if alone or now - c.stat().st_mtime > STALE_S:
                c.unlink()
                removed.append(c)
        except FileNotFoundError:       # finished or removed meanwhile
            pass
    fcntl.flock(lock, fcntl.LOCK_SH)
    _held[cache] = lock
    if removed:
        (say or _stderr)(f"fenics-fiber: removed {len(removed)} unfinished JIT compile"
                         f"{'s' if len(removed) > 1 else ''} left by an interrupted process "
                         f"in {cache}")
    return removed


def _stderr(line: str):
    print(line, file=sys.stderr, flush=True)

