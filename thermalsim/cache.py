"""The on-disk cache of ThermalSim (error matrices of occupancy pools).

Location: ``$THERMALSIM_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/thermalsim``, else
``~/.cache/thermalsim``. Everything in it can be rebuilt (a hit is verified before use,
docs/occupancy.md §5), so clearing it only costs time. ``thermalsim cache`` shows its size
and clears it.
"""
from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

__all__ = ["cache_dir", "CacheEntry", "cache_entries", "clear_cache", "format_bytes", "ProcessMemo"]

V = TypeVar("V")


class ProcessMemo(Generic[V]):
    """Immutable values this process has built, reused by later runs under the same key.

    The in-memory counterpart of the on-disk cache: a campaign worker runs thousands of
    scenarios that share their inputs. The caller's key must hold everything the value depends
    on (e.g. a file's digest); the value must be immutable, so reusing it cannot change a
    result. At most ``max_entries`` are kept, the least recently used dropped first; ``hits``
    and ``misses`` count lookups.
    """

    def __init__(self, max_entries: int):
        if max_entries < 1:
            raise ValueError("max_entries must be >= 1")
        self.max_entries = max_entries
        self._values: OrderedDict[Hashable, V] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._values)

    def clear(self) -> None:
        """Forget every value (the next lookup builds again)."""
        self._values.clear()

    def get_or_build(self, key: Hashable, build: Callable[[], V]) -> V:
        """The value kept under ``key``, or ``build()``'s, kept if it returns (an exception
        keeps nothing, so a bad input raises again next time)."""
        got = self._values.get(key)
        if got is not None:
            self._values.move_to_end(key)
            self.hits += 1
            return got
        self.misses += 1
        got = self._values[key] = build()
        while len(self._values) > self.max_entries:
            self._values.popitem(last=False)
        return got


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    env = os.environ.get("THERMALSIM_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "thermalsim"


@dataclass(frozen=True)
class CacheEntry:
    """One cached file: its path and size [bytes]."""

    path: Path
    size_bytes: int


def cache_entries(folder: Path | None = None) -> list[CacheEntry]:
    """Every regular file below the cache folder, largest first (empty if there is no cache)."""
    root = cache_dir() if folder is None else Path(folder)
    if not root.is_dir():
        return []
    out = [CacheEntry(p, p.stat().st_size) for p in root.rglob("*") if p.is_file() and not p.is_symlink()]
    return sorted(out, key=lambda e: (-e.size_bytes, str(e.path)))


def clear_cache(folder: Path | None = None) -> tuple[int, int]:
    """Delete every cached file (and the emptied sub-folders); returns (files, bytes) removed."""
    root = cache_dir() if folder is None else Path(folder)
    entries = cache_entries(root)
    n_bytes = 0
    for e in entries:
        e.path.unlink(missing_ok=True)
        n_bytes += e.size_bytes
    if root.is_dir():
        for sub in sorted((p for p in root.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
            try:
                sub.rmdir()
            except OSError:
                pass
    return len(entries), n_bytes


def format_bytes(n: int) -> str:
    """'70.2 MB' style size (decimal units)."""
    value = float(n)
    for unit in ("B", "kB", "MB", "GB"):
        if value < 1000 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1000
    return f"{value:.1f} GB"  # pragma: no cover
