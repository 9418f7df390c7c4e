"""The on-disk cache of ThermalSim (error matrices of occupancy pools).

Location: ``$THERMALSIM_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/thermalsim``, else
``~/.cache/thermalsim``. Everything in it can be rebuilt (a hit is verified before use,
docs/occupancy.md §5), so clearing it only costs time. ``thermalsim cache`` shows its size
and clears it.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["cache_dir", "CacheEntry", "cache_entries", "clear_cache", "format_bytes"]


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
