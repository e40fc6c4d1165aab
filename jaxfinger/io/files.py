"""Files written so that a crash never leaves half of one: atomic writes and writability checks.

Every writer here writes to a temporary file in the destination's folder, flushes and fsyncs it,
then moves it over the destination with `os.replace` (atomic on POSIX and Windows) and fsyncs
the folder, so a crash or an error never leaves a half-written file, and a failed write leaves
no temporary file behind.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterator
from typing import Any

import numpy as np

__all__ = [
    "atomic_path",
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_writable_dir",
    "check_writable_file",
    "fsync_directory",
]


def check_writable_dir(path: str | os.PathLike, *, create: bool = True) -> str:
    """Make sure `path` is (or can be created as) a writable directory; return it absolute.

    Raises:
      OSError: (with a readable message) when it is a file, cannot be created or is read-only.
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path) and not os.path.isdir(path):
        raise NotADirectoryError(f"{path} exists and is not a directory")
    if create:
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as err:
            raise type(err)(f"cannot create directory {path}: {err.strerror or err}") from None
    if not os.path.isdir(path):
        raise FileNotFoundError(f"directory {path} does not exist")
    # os.access is unreliable as root and on some network file systems: probe for real.
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".jaxfinger-probe-"):
            pass
    except OSError as err:
        raise PermissionError(f"directory {path} is not writable: {err.strerror or err}") from None
    return path


def check_writable_file(path: str | os.PathLike) -> str:
    """Make sure a file can be written at `path` (its folder exists and is writable).

    Nothing is created except a probe file that is removed at once.

    Raises:
      OSError: with a readable message otherwise.
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path} is a directory")
    folder = os.path.dirname(path)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise NotADirectoryError(f"cannot write {path}: {folder} is not a directory")
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path}: folder {folder} does not exist")
    check_writable_dir(folder, create=False)
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Context manager yielding a temporary path beside `path`, moved onto it on success.

    The temporary name keeps the suffix of `path` (so writers that infer the format from the
    suffix, e.g. `matplotlib`'s `savefig`, work). On an exception the temporary file is removed
    and the destination is untouched.

    Example:
      with atomic_path("fig.png") as tmp:
          fig.savefig(tmp)
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    stem, suffix = os.path.splitext(base)
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".tmp{suffix}", dir=folder)
    os.close(fd)
    try:
        yield tmp
        # mkstemp creates the file 0600; give the result the usual permissions (0666 & ~umask).
        os.chmod(tmp, 0o666 & ~_umask())
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        # BaseException: a KeyboardInterrupt mid-write must not leave a stray temporary file.
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    fsync_directory(folder)


def fsync_directory(directory: str) -> None:
    """Make a rename in `directory` durable; best effort (not possible on every platform)."""
    try:
        dir_fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` atomically (temporary file in the same folder, then rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 `text` to `path` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_savez(path: str | os.PathLike, **arrays: Any) -> None:
    """`np.savez_compressed` to exactly `path` (no suffix appended), atomically."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buffer.getvalue())
