"""Files the program writes and later reads back, written atomically and verified on reading.

- JSON documents carry `"checksum"`: the SHA-256 of their canonical JSON (sorted keys, compact
  separators) without that key. `read_json` recomputes it; a missing, truncated, edited or
  foreign file raises DamagedFile.
- Arrays (.npy, .npz) are verified against the SHA-256 of the file's bytes, which the writer
  returns and the referencing JSON record keeps (a state's `state_sha256`, a run's `files`).

Every write goes to a temporary file first (named by the writing process, so two processes
never share one) and is renamed into place, so a killed run leaves the old file or the new
one, never half of one. Non-finite floats are written as null.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from fenics_fiber.errors import FenicsFiberError


class DamagedFile(FenicsFiberError, RuntimeError):
    """A file the program reads back is missing or fails its check; str() is one line."""

    def __init__(self, path: Path, reason: str):
        self.path = Path(path)
        super().__init__(f"{path}: {reason}")


def clean(obj):
    """JSON-safe: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _digest(data: dict) -> str:
    body = {k: v for k, v in data.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _temporary(path: Path, suffix: str = "") -> Path:
    """This process's temporary name for path: PATH.<pid>.tmp[suffix]."""
    return path.with_name(f"{path.name}.{os.getpid()}.tmp{suffix}")


def _replace(tmp: Path, path: Path, write) -> None:
    """write(tmp), then rename onto path; the temporary file never survives a failure."""
    try:
        write(tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, data: dict, compact: bool = False) -> dict:
    """Write data (a dict) with its checksum, atomically; returns what was written.
    compact: on one line (json's C encoder, ~3.5x faster than the indented text, which
    Python's own encoder writes), for a record rewritten often; the same document."""
    path = Path(path)
    doc = clean(data)
    doc["checksum"] = _digest(doc)
    layout = {"separators": (",", ":")} if compact else {"indent": 1}
    _replace(_temporary(path), path,
             lambda tmp: tmp.write_text(json.dumps(doc, allow_nan=False, **layout)))
    return doc


def read_json(path: Path, what: str = "file") -> dict:
    """A JSON document written by write_json, verified; raises DamagedFile naming `path`."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise DamagedFile(path, f"{what} missing") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DamagedFile(path, f"{what} unreadable ({err.__class__.__name__})") from None
    try:
        doc = json.loads(text)
    except ValueError:
        raise DamagedFile(path, f"{what} is not complete JSON (truncated or damaged)") from None
    if not isinstance(doc, dict) or "checksum" not in doc:
        raise DamagedFile(path, f"{what} has no checksum (not written by fenics_fiber, or "
                          "by a version before checksums)")
    if doc["checksum"] != _digest(doc):
        raise DamagedFile(path, f"{what} fails its checksum (damaged or edited)")
    return doc


def content_hash(array: np.ndarray) -> str:
    """SHA-256 of an array's bytes (identifies a state independently of its file)."""
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save_arrays(path: Path, **arrays) -> str:
    """np.savez of named arrays, atomically; returns the file's SHA-256."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _replace(_temporary(path, ".npz"), path,
             lambda tmp: np.savez(tmp, **arrays))
    return sha256_file(path)


def verify(path: Path, sha256: str | None, what: str = "file") -> bytes:
    """The bytes of path; DamagedFile unless it exists and they hash to sha256."""
    path = Path(path)
    if not sha256:
        raise DamagedFile(path, f"{what} has no recorded checksum")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DamagedFile(path, f"{what} missing") from None
    except OSError as err:
        raise DamagedFile(path, f"{what} unreadable ({err.__class__.__name__})") from None
    if hashlib.sha256(data).hexdigest() != sha256:
        raise DamagedFile(path, f"{what} fails its checksum (damaged or replaced)")
    return data


def load_arrays(path: Path, sha256: str | None, what: str = "file") -> dict:
    """The arrays of an .npz written by save_arrays, verified (the file is read once)."""
    data = verify(path, sha256, what)
    try:
        with np.load(io.BytesIO(data)) as f:
            return {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError) as err:
        raise DamagedFile(path, f"{what} unreadable ({err.__class__.__name__})") from None
