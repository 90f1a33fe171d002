"""The one rule of a timed run's output directory: empty it first. A run or study resumes the
finished branches and seeds it finds, so timing it in a directory of an earlier run would time
nothing."""
import shutil
from pathlib import Path


def fresh(out: Path) -> Path:
    """`out`, with whatever an earlier run left there removed."""
    shutil.rmtree(out, ignore_errors=True)
    return out
