"""How a command ends: its exit status, and on failure one line on stderr, never a traceback.

`report_errors(action)` is the one way the command line and the study scripts fail: an input
or file error is one line (`prog: error: ...`) and exit 2 (or the error's own exit code),
Ctrl-C exits 130 and SIGTERM 143, each saying that the same command resumes, and anything else
is a defect: one line naming the file that keeps its traceback, exit 1. Under MPI a rank that
ends so aborts the job with that status.
"""
from __future__ import annotations

import errno
import os
import signal
import sys

from fenics_fiber.errors import FenicsFiberError


class Terminated(KeyboardInterrupt):
    """SIGTERM (a batch scheduler's time limit, `kill`), raised where Python next runs."""


def _terminate(signum, frame):
    raise Terminated()


def report_errors(action, prog: str = "fenics-fiber") -> int:
    """action()'s exit status (None: 0), with every input or file error as one line on stderr
    (`prog: error: ...`) and exit 2; Ctrl-C exits 130 and SIGTERM 143, each saying that the
    same command resumes; any other failure is one line naming the file that keeps its
    traceback, exit 1. The command line's and the study scripts' one way of failing."""
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return action() or 0
    except FenicsFiberError as err:
        return _error(prog, str(err), err.exit_code)
    except OSError as err:                 # a full disk, a directory that went away, ...
        where = f"{err.filename}: " if err.filename else ""
        hint = ("; free some space and rerun the same command: finished work is kept"
                if err.errno == errno.ENOSPC else "")
        return _error(prog, f"{where}{err.strerror or err}{hint}")
    except MemoryError:
        return _error(prog, "out of memory (the run is larger than this machine; see "
                      "docs/limits.md)")
    except Terminated:
        return _stopped(f"{prog}: terminated (SIGTERM); rerun the same command to resume", 143)
    except KeyboardInterrupt:
        return _stopped(f"{prog}: interrupted; rerun the same command to resume", 130)
    except Exception as err:               # noqa: BLE001 - a bug: no traceback on the screen
        return _internal_error(prog, err)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _stopped(line: str, code: int) -> int:
    """A signal's one line and exit status. Under MPI with other ranks, this rank aborts the
    job: a rank blocked in a collective (waiting for this one) cannot run Python's signal
    handler, and a rank that finalised while it waits would wait for ever."""
    print(line, file=sys.stderr, flush=True)
    return _end_other_ranks(code)


def _end_other_ranks(code: int) -> int:
    """Under MPI with other ranks, abort the job with `code` (they may wait for this rank in
    a collective for ever); `code` otherwise."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None and mpi.Is_initialized() and not mpi.Is_finalized() \
            and mpi.COMM_WORLD.size > 1:
        mpi.COMM_WORLD.Abort(code)
    return code


def _internal_error(prog: str, err: Exception) -> int:
    """A failure that is not the input's: its traceback into a file, one line naming it."""
    import tempfile
    import traceback
    try:
        fd, path = tempfile.mkstemp(prefix="fenics-fiber-error-", suffix=".txt")
        with os.fdopen(fd, "w") as f:
            f.write("".join(traceback.format_exception(err)))
        where = f"the traceback is in {path}"
    except OSError:
        where = "its traceback could not be saved"
    first = (str(err).splitlines() or [""])[0][:200]
    print(f"{prog}: internal error: {type(err).__name__}: {first} (a defect of fenics-fiber, "
          f"please report it; {where})", file=sys.stderr, flush=True)
    return _end_other_ranks(1)


def _error(prog: str, message: str, code: int = 2) -> int:
    message = " ".join(str(message).split())        # one line, whatever a library wrote
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code
