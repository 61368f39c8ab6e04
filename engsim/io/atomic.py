"""Atomic file writes: a crash or an error never leaves a half-written file.

Nothing is left behind on an error either: the temporary file beside the
target is removed whatever fails, the final rename included (``-o`` naming an
existing folder is refused before anything is written), and an ``OSError``
without a file name (a full disk: ``No space left on device``) is raised
again naming the target.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

__all__ = ["write_text_atomic", "write_bytes_atomic", "atomic_path", "named_os_error"]


def named_os_error(exc: OSError, path: Path) -> OSError:
    """``exc`` naming ``path`` (the target, not the temporary file) when it names no file."""
    if exc.filename is not None and Path(exc.filename) != path and not Path(exc.filename).name.startswith("."):
        return exc
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


class atomic_path:
    """Context manager yielding a temporary path beside ``path``; on success the
    temporary file is renamed over ``path``, on error it is removed.

    ``suffix`` keeps the extension (some writers pick the format from it); ``tag`` goes into the temporary
    file's name (``.NAME.TAG.XXXX.tmp.EXT``: a writer that may leave one behind when killed names it for
    whoever cleans up)."""

    def __init__(self, path, suffix: str | None = None, tag: str = ""):
        self.path = Path(path)
        self.suffix = self.path.suffix if suffix is None else suffix
        self.tag = tag

    def __enter__(self) -> Path:
        if self.path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "is a folder; give a file name", str(self.path))
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.{self.tag + '.' if self.tag else ''}",
                                       suffix=f".tmp{self.suffix}", dir=self.path.parent)
        except OSError as exc:
            raise named_os_error(exc, self.path) from None
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                os.replace(self.tmp, self.path)
                return False
            except OSError as err:
                self.tmp.unlink(missing_ok=True)
                raise named_os_error(err, self.path) from None
        self.tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            named = named_os_error(exc, self.path)
            if named is not exc:
                raise named from None
        return False


def write_bytes_atomic(path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def write_text_atomic(path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))
