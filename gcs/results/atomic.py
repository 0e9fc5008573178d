"""Atomic file writes: a killed run leaves either the old file or the new one, never half.

The data goes to a temporary file in the same directory (same file system, so the rename is
atomic), is flushed and fsynced, then renamed over the destination with ``os.replace``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["OutDirError", "atomic_write_bytes", "atomic_write_text", "prepare_out_dir"]


class OutDirError(ValueError):
    """A results folder that cannot be made or written in; ``str()`` is one line."""


def prepare_out_dir(path: Path) -> None:
    """Create the results folder ``path`` and prove it writable, before a run starts.

    A run that finds out at its end that it cannot write its results has wasted its time
    (and a SITL run has by then started a router and every child); this writes and removes
    a probe file instead. Raises :class:`OutDirError` naming the folder and the reason.
    """
    if path.exists() and not path.is_dir():
        raise OutDirError(f"{path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutDirError(f"{path}: cannot create the folder: {exc.strerror or exc}") from None
    try:
        fd, name = tempfile.mkstemp(dir=path, prefix=".write-probe.", suffix=".tmp")
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise OutDirError(f"{path}: cannot write in the folder: {exc.strerror or exc}") from None


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(tmp_name)
    try:
        # mkstemp makes the file private (0600); results are for everyone to read.
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
