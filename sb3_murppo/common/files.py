"""Writing files so that a failure loses nothing already saved."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """``write(partial)`` into a temporary file beside ``path``, then ``os.replace`` it over ``path``.

    The replace is atomic on one file system, so ``path`` is either the old file or the new one, never
    a partial one (a full disk, an exception, an interruption); the temporary file is always removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        write(partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def ensure_writable(folder: str | Path) -> Path:
    """Make ``folder`` if missing and check that a file can be written there; ``OSError`` if not.

    For the scripts' output flags, checked before any work starts.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=folder):
        pass
    return folder
