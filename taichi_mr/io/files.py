"""Writing output files so that none is ever left half-written.

A file is written under a temporary name beside it (``<name>.partial``), flushed to
disk and renamed over the old one with ``os.replace`` (atomic on POSIX), so a reader
sees the old file or the new one, never a mixture. A write that fails (a full disk,
a missing permission) removes the temporary file, leaves the old file as it was and
raises :class:`OutputError`, a one-line :class:`~taichi_mr.errors.TaichiMRError` that
names the file and the reason.
"""

from __future__ import annotations

import errno
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

from ..errors import TaichiMRError


class OutputError(TaichiMRError, OSError):
    """An output file could not be written (disk full, no permission, ...)."""


def reason(err: BaseException) -> str:
    """One line saying why an OS call failed ('No space left on device')."""
    if isinstance(err, OSError) and err.errno and err.strerror:
        return err.strerror
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def write_failure(path, err: BaseException, what: str = "", note: str = "") -> OutputError:
    """The OutputError for a failed write of ``path``: 'could not write ...: reason.'"""
    what = f"{what} " if what else ""
    note = f"; {note}" if note else ""
    return OutputError(f"could not write {what}{str(path)!r}: {reason(err)}{note}.")


def partial_path(path) -> Path:
    """The temporary name a file is written under before it replaces ``path``."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def remove_quietly(path) -> None:
    """Remove ``path`` if it exists, ignoring errors (clean-up after a failure)."""
    try:
        Path(path).unlink(missing_ok=True)
    except OSError:
        pass


def fsync_path(path) -> None:
    """Flush a file (or a folder's entries) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def replacing(path, what: str = ""):
    """``with replacing(path) as partial:`` write ``partial``; on success it replaces
    ``path`` atomically, on failure it is removed and :class:`OutputError` is raised
    (``path`` untouched)."""
    path = Path(path)
    partial = partial_path(path)
    try:
        yield partial
        fsync_path(partial)
        os.replace(partial, path)
    except OSError as err:
        if isinstance(err, OutputError):
            raise
        existed = path.exists()
        raise write_failure(path, err, what,
                            f"the previous {path.name} is kept" if existed else "") from None
    finally:
        remove_quietly(partial)


def atomic_write_text(path, text: str, what: str = "") -> Path:
    """Write ``text`` to ``path`` atomically (see the module docstring)."""
    path = Path(path)
    with replacing(path, what) as partial:
        with open(partial, "w", encoding="utf-8") as f:
            f.write(text)
    return path


def ensure_free_space(path, needed: int, what: str = "") -> None:
    """Raise OutputError (ENOSPC) unless the disk holding ``path`` has ``needed``
    bytes free, and 1 MiB more. For writes through HDF5, which h5py 3.16 / HDF5 2.0
    cannot survive failing (a failed flush crashes the process), so a full disk is
    refused before HDF5 sees it."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return
    if free < needed + (1 << 20):
        full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        raise write_failure(path, full, what, f"{free / 1e6:.1f} MB free, {what or 'it'} "
                            f"needs up to {needed / 1e6:.1f} MB")
