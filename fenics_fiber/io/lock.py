"""One writer per output directory: an exclusive lock held for the life of a command.

The lock is an advisory `flock` on DIR/.fenics_fiber.lock, which also records its holder (pid,
host, command, start time). The kernel releases a flock when its process ends in any way, so
a writer killed with SIGKILL leaves a record but no lock: the next writer takes the directory
over and says whose lock it was. A clean release empties the record (the file stays: removing
it would let two later writers lock two different files of one name). A directory inside a
locked one (a seed of a running study) counts as locked.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

from fenics_fiber.errors import FenicsFiberError

LOCK_NAME = ".fenics_fiber.lock"


class DirectoryLocked(FenicsFiberError, RuntimeError):
    """Another process writes the directory; str() is one line naming it and the holder."""


def _holder(text: str) -> str:
    """The recorded holder as `command` (pid N on host, since T), or what the file says."""
    try:
        h = json.loads(text)
        return (f"`{h['command']}` (pid {h['pid']} on {h['host']}, since {h['started']})")
    except (ValueError, TypeError, KeyError):
        return "an unknown process (its lock record is unreadable)"


def _try_flock(fd: int, path: Path, operation: int) -> bool:
    """flock(fd, operation | LOCK_NB): True when taken, False when another process holds it."""
    try:
        fcntl.flock(fd, operation | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    except OSError as err:         # a file system without locks (some network mounts)
        raise DirectoryLocked(f"{path.parent}: cannot lock this directory for writing "
                              f"({os.strerror(err.errno or errno.ENOLCK)})") from None


class OutputLock:
    """`with OutputLock(directory, command):` holds the directory for this process or raises
    DirectoryLocked; `taken_over` names the dead holder whose record it found, if any."""

    def __init__(self, directory: Path, command: str | None = None):
        self.path = Path(directory).resolve() / LOCK_NAME
        self.command = command or " ".join(["fenics-fiber", *sys.argv[1:]])[:300]
        self.fd: int | None = None
        self.taken_over: str | None = None

    def __enter__(self) -> "OutputLock":
        self._check_ancestors()
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        if not _try_flock(fd, self.path, fcntl.LOCK_EX):
            record = os.pread(fd, 4096, 0).decode("utf-8", "replace")
            os.close(fd)
            raise DirectoryLocked(f"{self.path.parent}: in use by {_holder(record)}; wait for "
                                  "it to end (or stop it), then rerun")
        left = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
        if left:
            self.taken_over = _holder(left)
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                  "command": self.command,
                                  "started": time.strftime("%Y-%m-%d %H:%M:%S")}).encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.ftruncate(self.fd, 0)
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None
        return False

    def _check_ancestors(self):
        """DirectoryLocked when a directory above this one is held by another writer."""
        for parent in self.path.parent.parents:
            lock = parent / LOCK_NAME
            try:
                fd = os.open(lock, os.O_RDONLY)
            except OSError:
                continue
            try:
                if not _try_flock(fd, lock, fcntl.LOCK_SH):
                    raise DirectoryLocked(
                        f"{self.path.parent}: inside {parent}, which is in use by "
                        f"{_holder(os.pread(fd, 4096, 0).decode('utf-8', 'replace'))}; wait "
                        "for it to end (or stop it), then rerun")
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)
