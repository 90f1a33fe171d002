"""Signals held while a step that must not be cut midway runs."""
from __future__ import annotations

import contextlib
import signal
import threading

STOPPING = (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)   # Ctrl-C, SIGTERM, a time limit


@contextlib.contextmanager
def held(signums=STOPPING):
    """Hold these signals while the block runs; a held signal is delivered to its own handler
    when the block ends (the first one, once). A handler that raises (Ctrl-C's, SIGTERM's,
    a time limit's) would otherwise unwind a library midway: SLEPc inside a petsc4py
    callback (left unusable), or FFCx inside a JIT compile (its cache entry left unfinished,
    fenics_fiber.jit_cache). Python handles signals in the main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    previous = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if got:
            signal.raise_signal(got[0])
