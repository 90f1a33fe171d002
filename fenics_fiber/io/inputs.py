"""The one reader of files a user gives (scenes, network files, imported .mat and .inp): whatever
is inside, reading ends in the parsed content or in one line naming the file.

`read_input(path, parse, bad)` reads the bytes, then `parse(bytes)`. A file that cannot be
read, and any failure of `parse` on what it holds (a library's IndexError on a text file named
.mat included), becomes `bad(reason)`: the caller's one-line error naming the key or option
that gave the file. Errors that already are one line (FenicsFiberError) pass unchanged.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, TypeVar

from fenics_fiber.errors import FenicsFiberError

T = TypeVar("T")
MAX_INPUT_BYTES = 1 << 30          # 1 GiB: far above any network or scene


def read_input(path: Path, parse: Callable[[bytes], T], bad: Callable[[str], FenicsFiberError],
               what: str = "file") -> T:
    """parse(the bytes of path), or bad(reason) for a file that is missing, unreadable, too
    large or that parse fails on."""
    path = Path(path)
    try:
        if path.is_dir():
            raise bad("is a directory, not a file")
        if path.stat().st_size > MAX_INPUT_BYTES:
            raise bad(f"is larger than {MAX_INPUT_BYTES >> 30} GiB (not a {what})")
        data = path.read_bytes()
    except FileNotFoundError:
        raise bad("no such file") from None
    except OSError as err:
        raise bad(f"cannot be read ({err.strerror or err.__class__.__name__})") from None
    try:
        return parse(data)
    except FenicsFiberError:
        raise
    except Exception as err:       # noqa: BLE001 - whatever the file holds
        detail = (str(err).splitlines() or [""])[0][:120]
        raise bad(f"not a readable {what} ({err.__class__.__name__}"
                  + (f": {detail}" if detail else "") + ")") from None
