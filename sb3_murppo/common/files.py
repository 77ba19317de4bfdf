"""Writing files so that a failure or a signal loses nothing already saved."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM held off for the block (a save): a signal that arrives meanwhile is acted on
    when the block ends, as a ``KeyboardInterrupt``, so a second Ctrl-C cannot break a half-written file.
    Outside the main thread (where Python cannot set handlers) the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {number: signal.signal(number, lambda signum, frame: received.append(signum))
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if received:
        raise KeyboardInterrupt(f"signal {received[0]} during a save; the save finished first")


def sigterm_as_interrupt():
    """SIGTERM handled as Ctrl-C (``KeyboardInterrupt``), so a command saves, stops its workers and keeps what
    has finished on either signal. Returns the handler it replaced (None outside the main thread, where
    Python cannot set handlers), for ``signal.signal(signal.SIGTERM, previous)`` afterwards."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    return signal.signal(signal.SIGTERM, interrupt)


def is_stream(path: str | Path) -> bool:
    """Whether ``path`` exists as something other than a file or a folder: a device or a pipe (``/dev/stdout``, a
    FIFO), which :func:`atomic_write` writes in place. Links are followed: ``/dev/stdout`` is a link to the
    process's stream."""
    path = Path(path)
    return path.exists() and not path.is_file() and not path.is_dir()


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """``write(partial)`` into a temporary file beside ``path``, then ``os.replace`` it over ``path``.

    The replace is atomic on one file system, so ``path`` is either the old file or the new one, never
    a partial one (a full disk, an exception, an interruption); the temporary file is always removed.
    The temporary file keeps ``path``'s suffix, for writers that pick the format by it (ffmpeg's ``.mp4``).
    A symbolic link to a file is kept: the file it names is replaced. Something that is not a file (a device
    or a pipe: ``/dev/stdout``, a FIFO) is written in place, as a stream: replacing it would put a regular file
    in its place (for root, even at ``/dev/stdout``).
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder")
    if is_stream(path):
        write(path)
        return path
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    with signals_deferred():
        try:
            write(partial)
            os.replace(partial, path)
        finally:
            partial.unlink(missing_ok=True)
    return path


def missing_folders(folder: str | Path) -> list[Path]:
    """``folder`` and the folders above it that do not exist yet, deepest first: what making it would make."""
    folder = Path(folder)
    return [path for path in (folder, *folder.parents) if not path.exists()]


def remove_empty(folders: list[Path]) -> None:
    """Remove those of ``folders`` (deepest first, as :func:`missing_folders` lists them) that are empty: the
    output folders a command made before it failed with nothing written."""
    for folder in folders:
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def check_writable(folder: str | Path) -> Path:
    """Check that a file can be written in ``folder``; ``OSError`` if not. Nothing is left behind: the folders
    that had to be made for the test are removed again (deepest first), so that a command refused by a later
    check leaves no empty output folder. The writers make them when they write (``atomic_write``, the exports,
    rl-zoo3's run folders).

    For the scripts' output flags, checked before any work starts.
    """
    folder = Path(folder)
    missing = missing_folders(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder):
            pass
    finally:
        remove_empty(missing)  # one that something else wrote into meanwhile is kept
    return folder


def ensure_writable(folder: str | Path) -> Path:
    """Make ``folder`` if missing and check that a file can be written there; ``OSError`` if not.

    For output folders whose command writes into them directly and removes them again if it fails before
    writing anything (``evaluate --out``, ``compare --out``); :func:`check_writable` leaves no folder at all.
    """
    Path(folder).mkdir(parents=True, exist_ok=True)
    return check_writable(folder)
