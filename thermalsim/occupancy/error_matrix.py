"""Error matrix: normalised Hamming distance between every pair of occupancy strings.

Paper §4.2 ("Error Matrix"): cell ``(a, b)`` is the number of positions where strings
``a`` and ``b`` differ divided by the string length,

    D[a, b] = (1 / L) * sum_i [x_a[i] != x_b[i]]            (paper §4.2, Hamming [2])

so ``D`` is symmetric with a zero diagonal and values in ``[0, 1]``.

Method: each string is bit-packed (``numpy.packbits``, 8 samples per byte, zero padded
to whole 64-bit words: 2880 samples -> 45 words). For a tile of rows ``I`` and columns
``J`` the XOR of the packed words is popcounted word by word and accumulated, so only
tiles of ``block_rows x block_cols`` live in memory besides the output. The popcount is
``numpy.bitwise_count`` (numpy >= 2.0) or, on older numpy, a 65 536-entry lookup table
on 16-bit words. Only tiles on or above the diagonal are computed; the lower triangle
is mirrored.

:func:`cached_hamming_matrix` stores the result as ``.npy`` keyed by a SHA-256 of the
packed strings and their length, and verifies every cache hit.

References
----------
[1] Jain et al., Energy Informatics 1:60 (2018), §4.2.
[2] R. W. Hamming, "Error detecting and error correcting codes", Bell System Technical
    Journal 29(2) (1950) 147–160.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from thermalsim.occupancy.strings import as_bits

__all__ = [
    "HAS_BITWISE_COUNT",
    "pack_strings",
    "hamming_counts_matrix",
    "hamming_matrix",
    "hamming_to_all",
    "content_key",
    "cached_hamming_matrix",
]

HAS_BITWISE_COUNT: bool = hasattr(np, "bitwise_count")
"""``True`` when numpy provides the ``bitwise_count`` ufunc (numpy >= 2.0)."""

_CACHE_FORMAT = "thermalsim.hamming/1"
Popcount = Literal["auto", "bitwise_count", "lut"]


def _lut16() -> np.ndarray:
    """Popcount of every 16-bit value (uint8, 65 536 entries)."""
    v = np.arange(1 << 16, dtype=np.uint32)
    count = np.zeros(1 << 16, dtype=np.uint8)
    for bit in range(16):
        count += ((v >> bit) & 1).astype(np.uint8)
    return count


def _check_bits_2d(bits: np.ndarray) -> np.ndarray:
    arr = as_bits(bits)
    if arr.ndim != 2:
        raise ValueError(f"expected a 2-D array (n_strings, length), got shape {arr.shape}")
    return arr


def pack_strings(bits: np.ndarray, *, word_bits: int = 64) -> np.ndarray:
    """Bit-pack 0/1 strings into unsigned words, zero padded.

    Parameters
    ----------
    bits : array_like
        ``(n, L)`` 0/1.
    word_bits : {64, 16}
        Word size of the result.

    Returns
    -------
    numpy.ndarray
        ``(n, ceil(L / word_bits))`` of ``uint64`` or ``uint16``. Padding bits are 0 in
        every string, so they never contribute to a distance.
    """
    arr = _check_bits_2d(bits)
    if word_bits not in (16, 64):
        raise ValueError("word_bits must be 16 or 64")
    packed = np.packbits(arr, axis=1)
    word_bytes = word_bits // 8
    pad = (-packed.shape[1]) % word_bytes
    if pad or packed.shape[1] == 0:
        packed = np.pad(packed, ((0, 0), (0, pad or word_bytes)))
    packed = np.ascontiguousarray(packed)
    return packed.view(np.uint64 if word_bits == 64 else np.uint16)


def _resolve_popcount(popcount: Popcount) -> str:
    if popcount == "auto":
        return "bitwise_count" if HAS_BITWISE_COUNT else "lut"
    if popcount == "bitwise_count" and not HAS_BITWISE_COUNT:
        raise ValueError("numpy.bitwise_count needs numpy >= 2.0; use popcount='lut'")
    if popcount not in ("bitwise_count", "lut"):
        raise ValueError(f"unknown popcount {popcount!r}")
    return popcount


def _tiles(arr: np.ndarray, block_rows: int, block_cols: int, popcount: Popcount):
    """Yield ``(i0, j0, counts)`` for every tile on or above the diagonal.

    ``counts`` is a view into a reused buffer: consume it before the next tile.
    """
    n, length = arr.shape
    method = _resolve_popcount(popcount)
    if block_rows < 1 or block_cols < 1:
        raise ValueError("block sizes must be >= 1")
    if n == 0 or length == 0:
        return
    acc_dtype = np.uint16 if length < (1 << 16) else np.uint32
    if method == "bitwise_count":
        words = pack_strings(arr, word_bits=64)
        lut = None
    else:
        words = pack_strings(arr, word_bits=16)
        lut = _lut16()
    words_t = np.ascontiguousarray(words.T)  # (n_words, n): column tiles are contiguous
    n_words = words.shape[1]
    xor = np.empty((block_rows, block_cols), dtype=words.dtype)
    cnt = np.empty((block_rows, block_cols), dtype=np.uint8)
    acc = np.empty((block_rows, block_cols), dtype=acc_dtype)
    for i0 in range(0, n, block_rows):
        m = min(block_rows, n - i0)
        rows = words[i0:i0 + m]
        # From the column tile that contains row i0: covers every j >= i for these rows.
        for j0 in range((i0 // block_cols) * block_cols, n, block_cols):
            k = min(block_cols, n - j0)
            x, c, a = xor[:m, :k], cnt[:m, :k], acc[:m, :k]
            a.fill(0)
            for w in range(n_words):
                np.bitwise_xor(rows[:, w, None], words_t[w, None, j0:j0 + k], out=x)
                if lut is None:
                    np.bitwise_count(x, out=c)
                else:
                    np.take(lut, x, out=c)
                np.add(a, c, out=a)
            yield i0, j0, a


def hamming_counts_matrix(
    bits: np.ndarray,
    *,
    block_rows: int = 128,
    block_cols: int = 256,
    popcount: Popcount = "auto",
) -> np.ndarray:
    """Number of differing positions between every pair of strings.

    Parameters
    ----------
    bits : array_like
        ``(n, L)`` 0/1 strings.
    block_rows, block_cols : int
        Tile size; working memory besides the output is about
        ``11 * block_rows * block_cols`` bytes.
    popcount : {"auto", "bitwise_count", "lut"}
        Popcount implementation (``"auto"``: ``bitwise_count`` when available).

    Returns
    -------
    numpy.ndarray
        ``(n, n)`` symmetric counts, ``uint16`` if ``L < 65 536`` else ``uint32``.
    """
    arr = _check_bits_2d(bits)
    n, length = arr.shape
    out = np.zeros((n, n), dtype=np.uint16 if length < (1 << 16) else np.uint32)
    for i0, j0, a in _tiles(arr, block_rows, block_cols, popcount):
        m, k = a.shape
        out[i0:i0 + m, j0:j0 + k] = a
        out[j0:j0 + k, i0:i0 + m] = a.T  # every tile value is exact: mirroring is safe
    return out


def hamming_matrix(
    bits: np.ndarray,
    *,
    block_rows: int = 128,
    block_cols: int = 256,
    popcount: Popcount = "auto",
) -> np.ndarray:
    """Normalised Hamming distance between every pair of strings (the error matrix).

    Parameters
    ----------
    bits : array_like
        ``(n, L)`` 0/1 strings, e.g. ``L = 2880`` samples of 30 s.
    block_rows, block_cols, popcount
        See :func:`hamming_counts_matrix`.

    Returns
    -------
    numpy.ndarray
        ``(n, n)`` ``float32`` in ``[0, 1]``: share of the ``L`` positions that differ
        (count times ``float32(1 / L)``). Symmetric, zero diagonal. Multiply by 100 for
        the paper's error percent. Memory: the output (``4 n^2`` bytes) plus one tile.
    """
    arr = _check_bits_2d(bits)
    n, length = arr.shape
    out = np.zeros((n, n), dtype=np.float32)
    if length == 0:
        return out
    scale = np.float32(1.0 / length)
    tile = np.empty((block_rows, block_cols), dtype=np.float32)
    for i0, j0, a in _tiles(arr, block_rows, block_cols, popcount):
        m, k = a.shape
        t = tile[:m, :k]
        np.multiply(a, scale, out=t, dtype=np.float32)
        out[i0:i0 + m, j0:j0 + k] = t
        out[j0:j0 + k, i0:i0 + m] = t.T
    return out


def hamming_to_all(string: np.ndarray, bits: np.ndarray) -> np.ndarray:
    """Normalised Hamming distance from one string to each row of ``bits``.

    Parameters
    ----------
    string : array_like
        ``(L,)`` 0/1.
    bits : array_like
        ``(n, L)`` 0/1.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` ``float64`` in ``[0, 1]``.
    """
    one = as_bits(string, name="string")
    arr = _check_bits_2d(bits)
    if one.shape != (arr.shape[1],):
        raise ValueError(f"string has shape {one.shape}, pool strings have length {arr.shape[1]}")
    if arr.shape[1] == 0:
        return np.zeros(arr.shape[0])
    return np.count_nonzero(arr != one[None, :], axis=1) / arr.shape[1]


# ------------------------------------------------------------------------------ cache


def content_key(bits: np.ndarray) -> str:
    """SHA-256 (hex) identifying a set of strings: format tag, n, L and packed bits."""
    arr = _check_bits_2d(bits)
    n, length = arr.shape
    h = hashlib.sha256()
    h.update(f"{_CACHE_FORMAT};n={n};L={length};".encode())
    h.update(np.ascontiguousarray(np.packbits(arr, axis=1)).tobytes())
    return h.hexdigest()


def _matrix_digest(matrix: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(matrix).tobytes()).hexdigest()


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _spot_check(matrix: np.ndarray, arr: np.ndarray, n_pairs: int = 16) -> bool:
    """Recompute a few deterministic cells directly (catches a matrix of other strings)."""
    n, length = arr.shape
    if n == 0:
        return True
    rng = np.random.default_rng(n * 1_000_003 + length)
    i = rng.integers(0, n, n_pairs)
    j = rng.integers(0, n, n_pairs)
    direct = np.count_nonzero(arr[i] != arr[j], axis=1).astype(np.float32)
    if length:
        direct *= np.float32(1.0 / length)
    return bool(np.array_equal(matrix[i, j], direct))


def cached_hamming_matrix(
    bits: np.ndarray, cache_dir: str | os.PathLike, **kwargs: object
) -> np.ndarray:
    """:func:`hamming_matrix` with an on-disk cache keyed by content.

    Parameters
    ----------
    bits : array_like
        ``(n, L)`` 0/1 strings.
    cache_dir : path
        Directory for ``hamming-<key>.npy`` and its ``hamming-<key>.json`` sidecar
        (created if missing). ``<key>`` is :func:`content_key` of ``bits``.
    **kwargs
        Passed to :func:`hamming_matrix` on a miss.

    Returns
    -------
    numpy.ndarray
        ``(n, n)`` ``float32``.

    Notes
    -----
    A hit is used only if the sidecar names the same key, ``n`` and ``L``, the loaded
    array has shape ``(n, n)`` and dtype ``float32``, its SHA-256 equals the one
    recorded when it was written, and 16 cells recomputed from ``bits`` match.
    Otherwise a ``RuntimeWarning`` says why and the matrix is rebuilt and rewritten.
    Files are written atomically (temporary file + rename).
    """
    arr = _check_bits_2d(bits)
    n, length = arr.shape
    key = content_key(arr)
    directory = Path(cache_dir)
    directory.mkdir(parents=True, exist_ok=True)
    npy = directory / f"hamming-{key}.npy"
    meta_path = directory / f"hamming-{key}.json"
    if npy.exists() and meta_path.exists():
        problem = None
        try:
            meta = json.loads(meta_path.read_text())
            matrix = np.load(npy, allow_pickle=False)
            if meta.get("format") != _CACHE_FORMAT or meta.get("key") != key:
                problem = "sidecar key does not match the strings"
            elif meta.get("n") != n or meta.get("length") != length:
                problem = "sidecar n/L do not match the strings"
            elif matrix.shape != (n, n) or matrix.dtype != np.float32:
                problem = f"cached array has shape {matrix.shape} dtype {matrix.dtype}"
            elif _matrix_digest(matrix) != meta.get("matrix_sha256"):
                problem = "cached array does not match its recorded SHA-256 (corrupt)"
            elif not _spot_check(matrix, arr):
                problem = "cached array disagrees with distances recomputed from the strings"
        except (OSError, ValueError, json.JSONDecodeError) as exc:
            problem = f"unreadable cache ({exc})"
        if problem is None:
            return matrix
        warnings.warn(f"ignoring error-matrix cache {npy}: {problem}", RuntimeWarning, stacklevel=2)
    matrix = hamming_matrix(arr, **kwargs)  # type: ignore[arg-type]
    _atomic_write(npy, lambda fh: np.save(fh, matrix, allow_pickle=False))
    meta = {
        "format": _CACHE_FORMAT,
        "key": key,
        "n": n,
        "length": length,
        "dtype": "float32",
        "matrix_sha256": _matrix_digest(matrix),
    }
    _atomic_write(meta_path, lambda fh: fh.write(json.dumps(meta, indent=1).encode()))
    return matrix
