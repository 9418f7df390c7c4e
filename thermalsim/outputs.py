"""Crash-safe output files: written to a temporary name beside the target and renamed into
place only when complete, so an interrupted or failed write never leaves a file that looks
complete. A write that fails (disk full, unwritable folder, ...) raises ``OutputError`` naming
the path; commands turn it into exit code 4 (docs/exit-codes.md).

Use ``atomic_path`` for writers that want a path (``DataFrame.to_csv``, ``Figure.savefig``)
and ``write_text`` / ``write_bytes`` for small files.
"""
from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path
from typing import Iterator


class OutputError(OSError):
    """An output could not be written; ``path`` is the file (or folder) concerned."""

    def __init__(self, path: str | Path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"cannot write {self.path}: {reason}")


def output_error(path: str | Path, exc: OSError) -> OutputError:
    """An ``OutputError`` for ``path`` saying in words what ``exc`` means (disk full, ...)."""
    return OutputError(path, _reason(exc))


def _reason(exc: OSError) -> str:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device"
    if exc.errno == errno.EFBIG:
        return "file size limit reached (the file cannot grow: ulimit -f or the file system's limit)"
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "permission denied (or read-only file system)"
    if exc.errno in (errno.EEXIST, errno.ENOTDIR):
        return "a part of the path is a file, not a folder"
    return exc.strerror or str(exc)


def ensure_dir(path: str | Path) -> Path:
    """Create a folder (and parents); ``OutputError`` if that is impossible."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(p, _reason(exc)) from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(p, "folder is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it to ``path``.

    The temporary name keeps the target's extension (``suffix``), so libraries that choose the
    format from it (matplotlib, pandas) behave. On any failure the temporary file is removed
    and an ``OSError`` becomes ``OutputError(path)``.
    """
    target = Path(path)
    try:
        ensure_dir(target.parent)
    except OutputError as exc:     # name the file the user asked for, not only its folder
        raise OutputError(target, f"its folder {exc.path}: {exc.reason}") from None
    ext = target.suffix if suffix is None else suffix
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".tmp{ext}", dir=target.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(target, _reason(exc)) from None
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, _plain_open_mode(target))
        os.replace(tmp, target)
    except OSError as exc:
        _discard(tmp)
        raise OutputError(target, _reason(exc)) from None
    except BaseException:
        _discard(tmp)
        raise


def _plain_open_mode(target: Path) -> int:
    """The permission bits ``open(target, "w")`` would leave: an existing file keeps its own,
    a new one gets 0o666 less the umask. ``mkstemp`` creates its file 0o600, which would make
    every result private to its writer (a shared results folder, a web server, a colleague)."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


def _umask() -> int:
    """The process's umask, read without changing it where Linux tells it (``os.umask`` can
    only be read by setting it, which races with other threads creating files)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def _discard(p: Path) -> None:
    try:
        p.unlink()
    except OSError:
        pass


def write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    return write_bytes(path, text.encode(encoding))
