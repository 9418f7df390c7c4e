"""Injecting occupancy prediction errors with the error matrix (paper §4.2, §4.4).

Procedure (paper, "Error Matrix" and "Evaluation Setup"): to give the day of one room an
error of ``e`` %,

1. take the *reference* string: the actual string itself if it is in the pool, else its
   nearest pool string (:func:`reference_index`);
2. collect the pool strings whose normalised Hamming distance to the reference is
   ``e`` % within the tolerance (:func:`candidates`);
3. pick one at random with a seeded generator: that is the *erroneous* prediction
   (:func:`inject`). The paper evaluates 15 patterns per (day, error level):
   :func:`patterns` returns 15 distinct picks.

``e = 0`` gives the actual string itself (perfect prediction).

Tolerance
---------
Default :data:`DEFAULT_TOLERANCE_PCT` = 1 percentage point: a candidate for 10 % lies
in [9 %, 11 %] (259–316 of 2880 samples differ). The paper matched "288 out of 2880"
against a pool of 50 people x 1 year; with a pool of a few thousand strings exact
matches are rare. ±1 pp keeps the windows of the paper's levels (5 pp apart) disjoint
with 3 pp between them, and the achieved error within 20 % of the lowest level.

Seeding
-------
Picks are reproducible and independent of call order: the generator for
(day, room, error level) is derived from the scenario seed with
``numpy.random.SeedSequence(seed, spawn_key=(1, day, room_key, error_key))``
(:func:`selection_rng`). It draws one permutation of the candidates (sorted by pool
index); pattern ``p`` is element ``p`` of it, so the 15 patterns are distinct and
pattern ``p`` is the same whether or not the others are computed. With
``replace=True`` each pattern instead draws one candidate from its own generator
(spawn key extended by ``p``). ``room_key`` is the first 8 bytes of SHA-256 of the room
name, ``error_key`` = round(1000 e).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from thermalsim.occupancy.error_matrix import hamming_to_all
from thermalsim.occupancy.strings import as_bits

__all__ = [
    "DEFAULT_TOLERANCE_PCT",
    "PAPER_ERROR_LEVELS_PCT",
    "PAPER_N_PATTERNS",
    "NoCandidateError",
    "Injection",
    "reference_index",
    "candidates",
    "candidate_counts",
    "selection_rng",
    "inject",
    "patterns",
]

DEFAULT_TOLERANCE_PCT: float = 1.0
"""Half-width of the accepted error window [percentage points]."""

PAPER_ERROR_LEVELS_PCT: tuple[float, ...] = (0.0, 5.0, 10.0, 15.0, 20.0)
"""Error levels of the paper's protocol [%] (§4.4)."""

PAPER_N_PATTERNS: int = 15
"""Erroneous patterns per (day, error level) in the paper (§4.4)."""

_PURPOSE_INJECT = 1  # first spawn-key element: picks of erroneous strings
_EPS = 1e-6  # absolute slack on distances [-] (float32 rounding of count / L)


class NoCandidateError(LookupError):
    """Too few pool strings lie at the requested error level.

    Attributes
    ----------
    n_candidates : int
        Pool strings within the window.
    needed : int
        How many were needed.
    error_pct, tolerance_pct : float
        The window ``error_pct ± tolerance_pct`` [%].
    """

    def __init__(
        self, n_candidates: int, needed: int, error_pct: float, tolerance_pct: float,
        context: str = "",
    ) -> None:
        self.n_candidates = n_candidates
        self.needed = needed
        self.error_pct = error_pct
        self.tolerance_pct = tolerance_pct
        where = f" for {context}" if context else ""
        super().__init__(
            f"{n_candidates} pool string(s) at {error_pct:g} % ± {tolerance_pct:g} pp from the "
            f"reference{where}, {needed} needed; grow the pool (occupancy.pool = \"real+generated\", "
            "occupancy.pool_generated), widen occupancy.tolerance_pct, or set occupancy.replace = true "
            "to allow repeated picks (`thermalsim validate` shows the candidates per level)"
        )


@dataclass(frozen=True, eq=False)
class Injection:
    """One erroneous prediction for one (day, room).

    Attributes
    ----------
    bits : numpy.ndarray
        ``(L,)`` ``uint8`` predicted occupancy (read-only).
    pool_index : int or None
        Pool index of the pick; for ``error_pct = 0`` the reference index if the actual
        string is in the pool, else ``None`` (the actual string is returned).
    reference_index : int
        Pool index of the reference string.
    reference_distance_pct : float
        Distance actual -> reference [%] (0 when the actual string is in the pool).
    target_error_pct : float
        Requested error level [%].
    achieved_error_pct : float
        Distance of the prediction from the ACTUAL string [%].
    distance_to_reference_pct : float
        Distance of the prediction from the reference [%] (within the tolerance).
    """

    bits: np.ndarray
    pool_index: int | None
    reference_index: int
    reference_distance_pct: float
    target_error_pct: float
    achieved_error_pct: float
    distance_to_reference_pct: float

    def __post_init__(self) -> None:
        b = np.array(self.bits, dtype=np.uint8, copy=True)
        b.setflags(write=False)
        object.__setattr__(self, "bits", b)


def _pool_2d(pool_bits: np.ndarray) -> np.ndarray:
    arr = as_bits(pool_bits, name="pool_bits")
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise ValueError(f"pool_bits must be a non-empty (n, L) array, got shape {arr.shape}")
    return arr


def reference_index(actual_bits: np.ndarray, pool_bits: np.ndarray) -> tuple[int, float]:
    """The reference string for an actual day (paper §4.2).

    Parameters
    ----------
    actual_bits : array_like
        ``(L,)`` actual occupancy.
    pool_bits : array_like
        ``(n, L)`` pool strings.

    Returns
    -------
    index : int
        Pool index of the actual string if present (first occurrence), else of its
        nearest string (lowest index on ties).
    distance : float
        Normalised Hamming distance actual -> reference [-] (0 if present).
    """
    pool = _pool_2d(pool_bits)
    d = hamming_to_all(actual_bits, pool)
    i = int(np.argmin(d))
    return i, float(d[i])


def candidates(
    distances_row: np.ndarray,
    error_pct: float,
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
    *,
    exclude: Sequence[int] = (),
) -> np.ndarray:
    """Pool indices whose distance is ``error_pct ± tolerance_pct``.

    Parameters
    ----------
    distances_row : array_like
        ``(n,)`` normalised distances [-] from the reference (a row of the error matrix).
    error_pct : float
        Target error [%].
    tolerance_pct : float
        Half-width of the window [percentage points], >= 0.
    exclude : sequence of int
        Indices never returned (e.g. the reference itself).

    Returns
    -------
    numpy.ndarray
        Ascending ``int64`` indices with ``|100 d - error_pct| <= tolerance_pct``.
    """
    if tolerance_pct < 0:
        raise ValueError("tolerance_pct must be >= 0")
    if not 0 <= error_pct <= 100:
        raise ValueError("error_pct must be in [0, 100]")
    d = np.asarray(distances_row, dtype=np.float64)
    ok = np.abs(d - error_pct / 100.0) <= tolerance_pct / 100.0 + _EPS
    if len(exclude):
        ok[np.asarray(exclude, dtype=np.int64)] = False
    return np.flatnonzero(ok).astype(np.int64)


def candidate_counts(
    distances: np.ndarray,
    indices: Sequence[int] | np.ndarray,
    error_levels_pct: Sequence[float] = PAPER_ERROR_LEVELS_PCT[1:],
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
) -> np.ndarray:
    """How many candidates each pool member has at each error level (self excluded).

    Parameters
    ----------
    distances : array_like
        ``(n, n)`` error matrix [-].
    indices : sequence of int
        Pool members used as references.
    error_levels_pct : sequence of float
        Levels [%].
    tolerance_pct : float
        Window half-width [pp].

    Returns
    -------
    numpy.ndarray
        ``(len(indices), len(error_levels_pct))`` ``int64``.
    """
    out = np.zeros((len(indices), len(error_levels_pct)), dtype=np.int64)
    for r, i in enumerate(indices):
        row = np.asarray(distances[i])
        for c, e in enumerate(error_levels_pct):
            out[r, c] = candidates(row, e, tolerance_pct, exclude=(int(i),)).size
    return out


def _room_key(room: str) -> int:
    return int.from_bytes(hashlib.sha256(room.encode("utf-8")).digest()[:8], "little")


def selection_rng(
    seed: int, day: int, room: str, error_pct: float, pattern: int | None = None
) -> np.random.Generator:
    """Generator for the picks of one (day, room, error level[, pattern]).

    Parameters
    ----------
    seed : int
        Scenario seed (>= 0).
    day : int
        Day index in the run (>= 0).
    room : str
        Room name.
    error_pct : float
        Error level [%].
    pattern : int, optional
        Pattern index, for with-replacement picks only.

    Returns
    -------
    numpy.random.Generator
        ``PCG64(SeedSequence(seed, spawn_key=(1, day, room_key, error_key[, pattern])))``.
    """
    if seed < 0 or day < 0 or (pattern is not None and pattern < 0):
        raise ValueError("seed, day and pattern must be >= 0")
    key = [_PURPOSE_INJECT, int(day), _room_key(room), int(round(error_pct * 1000))]
    if pattern is not None:
        key.append(int(pattern))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=tuple(key))))


def _make(
    actual: np.ndarray, pool: np.ndarray, pick: int | None, ref: int, ref_d: float,
    ref_row: np.ndarray, error_pct: float,
) -> Injection:
    length = actual.shape[0]
    if pick is None:  # 0 %: the actual string itself
        return Injection(actual, ref if ref_d == 0 else None, ref, 100.0 * ref_d, 0.0, 0.0,
                         100.0 * ref_d)
    bits = pool[pick]
    achieved = 100.0 * np.count_nonzero(bits != actual) / length
    return Injection(bits, int(pick), ref, 100.0 * ref_d, error_pct, float(achieved),
                     100.0 * float(ref_row[pick]))


def _reference_and_row(
    actual: np.ndarray, pool: np.ndarray, matrix: np.ndarray | None, actual_index: int | None = None
) -> tuple[int, float, np.ndarray]:
    if matrix is not None and matrix.shape != (pool.shape[0], pool.shape[0]):
        raise ValueError(f"matrix must be ({pool.shape[0]}, {pool.shape[0]})")
    if matrix is not None and actual_index is not None and np.array_equal(pool[actual_index], actual):
        # the actual string is pool[actual_index]: its reference is its first occurrence in the
        # pool, the first zero of its error-matrix row (a distance is 0 only between equal
        # strings: one differing sample is 1/2880) - what ``reference_index`` finds, without
        # comparing it with every pool string
        ref, ref_d = int(np.flatnonzero(matrix[actual_index] == 0)[0]), 0.0
    else:
        ref, ref_d = reference_index(actual, pool)
    if matrix is not None:
        row = np.asarray(matrix[ref], dtype=np.float64)
    else:
        row = hamming_to_all(pool[ref], pool)
    return ref, ref_d, row


def inject(
    actual_bits: np.ndarray,
    pool_bits: np.ndarray,
    error_pct: float,
    rng: np.random.Generator,
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
    exclude_self: bool = True,
    *,
    matrix: np.ndarray | None = None,
) -> Injection:
    """One erroneous prediction at ``error_pct`` (paper §4.2).

    Parameters
    ----------
    actual_bits : array_like
        ``(L,)`` actual occupancy of the (day, room).
    pool_bits : array_like
        ``(n, L)`` pool strings.
    error_pct : float
        Target error [%]; 0 returns the actual string.
    rng : numpy.random.Generator
        Picks uniformly among the candidates.
    tolerance_pct : float
        Window half-width [pp].
    exclude_self : bool
        Never pick the reference string itself.
    matrix : array_like, optional
        ``(n, n)`` error matrix of the pool; saves recomputing the reference's row.

    Returns
    -------
    Injection

    Raises
    ------
    NoCandidateError
        No pool string in the window.
    """
    actual = as_bits(actual_bits, name="actual_bits")
    pool = _pool_2d(pool_bits)
    if actual.shape != (pool.shape[1],):
        raise ValueError(f"actual_bits has shape {actual.shape}, pool strings {pool.shape[1]}")
    ref, ref_d, row = _reference_and_row(actual, pool, matrix)
    if error_pct == 0:
        return _make(actual, pool, None, ref, ref_d, row, 0.0)
    cand = candidates(row, error_pct, tolerance_pct, exclude=(ref,) if exclude_self else ())
    if cand.size == 0:
        raise NoCandidateError(0, 1, error_pct, tolerance_pct)
    return _make(actual, pool, int(rng.choice(cand)), ref, ref_d, row, float(error_pct))


def patterns(
    actual_bits: np.ndarray,
    pool_bits: np.ndarray,
    error_pct: float,
    n_patterns: int = PAPER_N_PATTERNS,
    *,
    seed: int,
    day: int = 0,
    room: str = "",
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
    exclude_self: bool = True,
    replace: bool = False,
    pattern_indices: Sequence[int] | None = None,
    matrix: np.ndarray | None = None,
    actual_index: int | None = None,
) -> list[Injection]:
    """The paper's erroneous patterns for one (day, room, error level).

    Parameters
    ----------
    actual_bits, pool_bits, error_pct, tolerance_pct, exclude_self, matrix
        As for :func:`inject`.
    n_patterns : int
        Number of patterns (paper: 15).
    seed : int
        Scenario seed; with ``day`` and ``room`` it fixes the picks (module docstring).
    day : int
        Day index in the run.
    room : str
        Room name.
    replace : bool
        Allow the same string in several patterns (only when asked: the default
        raises if fewer than ``n_patterns`` candidates exist).
    pattern_indices : sequence of int, optional
        Compute only these patterns (each < ``n_patterns``); same picks as in the
        full list.
    actual_index : int, optional
        Pool index of ``actual_bits`` where the caller drew it from the pool: with
        ``matrix`` the reference is then read from the matrix (same result as
        :func:`reference_index`; ignored if ``pool_bits[actual_index]`` differs).

    Returns
    -------
    list of Injection
        One per pattern index, in the order requested. For ``error_pct = 0`` each is
        the actual string.

    Raises
    ------
    NoCandidateError
        Fewer than ``n_patterns`` candidates and ``replace=False``, or none at all.
    """
    actual = as_bits(actual_bits, name="actual_bits")
    pool = _pool_2d(pool_bits)
    if actual.shape != (pool.shape[1],):
        raise ValueError(f"actual_bits has shape {actual.shape}, pool strings {pool.shape[1]}")
    if n_patterns < 1:
        raise ValueError("n_patterns must be >= 1")
    wanted = list(range(n_patterns)) if pattern_indices is None else [int(p) for p in pattern_indices]
    if any(not 0 <= p < n_patterns for p in wanted):
        raise ValueError(f"pattern indices must be in [0, {n_patterns})")
    ref, ref_d, row = _reference_and_row(actual, pool, matrix, actual_index)
    if error_pct == 0:
        return [_make(actual, pool, None, ref, ref_d, row, 0.0) for _ in wanted]
    cand = candidates(row, error_pct, tolerance_pct, exclude=(ref,) if exclude_self else ())
    context = f"day {day} room {room!r}"
    if cand.size == 0 or (cand.size < n_patterns and not replace):
        raise NoCandidateError(int(cand.size), n_patterns, error_pct, tolerance_pct, context)
    if replace:
        picks = [int(selection_rng(seed, day, room, error_pct, p).choice(cand)) for p in wanted]
    else:
        order = selection_rng(seed, day, room, error_pct).permutation(cand)
        picks = [int(order[p]) for p in wanted]
    return [_make(actual, pool, p, ref, ref_d, row, float(error_pct)) for p in picks]
