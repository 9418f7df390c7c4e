"""The pure core of the occupancy / error-injector service.

:class:`OccupancyInjector` serves, per 30-s tick, the *actual* occupancy of every room
and, per 10-min step, the *predicted* occupancy over the MPC horizon (paper §4.2: a
10-min interval is predicted unoccupied only if all its 20 predicted 30-s samples are).
It holds no messaging code; the bus service wraps it.

:func:`build_assignment` makes its inputs for one scenario: which real weekday string
each room lives on each simulated day (the same for every error level and pattern),
and the erroneous prediction of each (day, room) for one error level and pattern index
(:func:`~thermalsim.occupancy.injection.patterns`).

Time: tick ``k`` is the 30-s step ``[30 k, 30 (k + 1))`` s after local midnight of
simulated day 0; sequences are the days' strings concatenated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from thermalsim.occupancy.injection import (
    DEFAULT_TOLERANCE_PCT,
    PAPER_ERROR_LEVELS_PCT,
    PAPER_N_PATTERNS,
    NoCandidateError,
    candidate_counts,
    patterns,
)
from thermalsim.occupancy.pool import OccupancyPool
from thermalsim.occupancy.strings import (
    FORECAST_STEPS_PER_DAY,
    SAMPLES_PER_DAY,
    TICKS_PER_FORECAST_STEP,
    as_bits,
    forecast_10min,
)

__all__ = [
    "OccupancyInjector",
    "Pick",
    "Assignment",
    "eligible_actuals",
    "build_assignment",
]

_PURPOSE_ASSIGN = 2  # first spawn-key element: assignment of actual strings to rooms


class OccupancyInjector:
    """Actual occupancy per tick and predicted 10-min occupancy per forecast step.

    Parameters
    ----------
    actual : mapping of str to array_like
        Per room, ``uint8`` 0/1 actual occupancy at 30 s.
    predicted : mapping of str to array_like
        Per room (same rooms), predicted occupancy at 30 s, same length as ``actual``.
        Both must cover the simulated period plus at least the forecast horizon; the
        caller is responsible for that (e.g. :func:`build_assignment` adds a
        look-ahead day). Lengths must be equal and a multiple of 20.

    Notes
    -----
    Arrays are copied and made read-only; the 10-min forecast of the whole predicted
    sequence is computed once.
    """

    def __init__(
        self, actual: Mapping[str, np.ndarray], predicted: Mapping[str, np.ndarray]
    ) -> None:
        if set(actual) != set(predicted):
            raise ValueError(
                f"actual and predicted name different rooms: {sorted(actual)} vs {sorted(predicted)}"
            )
        if not actual:
            raise ValueError("no rooms")
        self._rooms = tuple(sorted(actual))
        lengths = set()
        self._actual: dict[str, np.ndarray] = {}
        self._forecast: dict[str, np.ndarray] = {}
        for room in self._rooms:
            a = np.array(as_bits(actual[room], name=f"actual[{room!r}]"), copy=True)
            p = as_bits(predicted[room], name=f"predicted[{room!r}]")
            if a.ndim != 1 or p.shape != a.shape:
                raise ValueError(
                    f"room {room!r}: actual {a.shape} and predicted {p.shape} must be equal 1-D"
                )
            lengths.add(a.shape[0])
            a.setflags(write=False)
            f = forecast_10min(p)
            f.setflags(write=False)
            self._actual[room] = a
            self._forecast[room] = f
        if len(lengths) != 1:
            raise ValueError(f"rooms have different sequence lengths: {sorted(lengths)}")
        self._n_ticks = lengths.pop()

    @classmethod
    def from_assignment(cls, assignment: Assignment) -> OccupancyInjector:
        """Injector for the sequences of a :class:`Assignment`."""
        return cls(assignment.actual, assignment.predicted)

    @property
    def rooms(self) -> tuple[str, ...]:
        """Room names, sorted."""
        return self._rooms

    @property
    def n_ticks(self) -> int:
        """Length of the sequences [30-s ticks]."""
        return self._n_ticks

    def actual_at(self, tick: int) -> dict[str, int]:
        """Actual occupancy of every room during tick ``tick``.

        Parameters
        ----------
        tick : int
            30-s step index from the start of the run, ``0 <= tick < n_ticks``.

        Returns
        -------
        dict of str to int
            0 or 1 per room.
        """
        t = int(tick)
        if not 0 <= t < self._n_ticks:
            raise IndexError(f"tick {tick} outside the data [0, {self._n_ticks})")
        return {room: int(self._actual[room][t]) for room in self._rooms}

    def forecast_at(self, tick: int, horizon_steps: int = FORECAST_STEPS_PER_DAY) -> dict[str, np.ndarray]:
        """Predicted 10-min occupancy from the interval that starts at ``tick``.

        Parameters
        ----------
        tick : int
            Start of the first interval [30-s ticks]; a multiple of 20 (10 min).
        horizon_steps : int
            Number of 10-min intervals (default 144 = 24 h).

        Returns
        -------
        dict of str to numpy.ndarray
            Per room, ``uint8`` ``(horizon_steps,)``; element ``j`` covers ticks
            ``[tick + 20 j, tick + 20 (j + 1))`` and is 1 unless all 20 predicted 30-s
            samples are 0.

        Raises
        ------
        ValueError
            ``tick`` is not a multiple of 20, negative, or the horizon runs past the data.
        """
        t, h = int(tick), int(horizon_steps)
        if t < 0 or t % TICKS_PER_FORECAST_STEP:
            raise ValueError(f"tick {tick} must be a non-negative multiple of {TICKS_PER_FORECAST_STEP}")
        if h < 1:
            raise ValueError("horizon_steps must be >= 1")
        end = t + h * TICKS_PER_FORECAST_STEP
        if end > self._n_ticks:
            raise ValueError(
                f"forecast from tick {t} for {h} x 10 min needs ticks up to {end}, "
                f"data end at {self._n_ticks}: extend the predicted sequences"
            )
        j = t // TICKS_PER_FORECAST_STEP
        return {room: self._forecast[room][j:j + h].copy() for room in self._rooms}


@dataclass(frozen=True)
class Pick:
    """Provenance of one (day, room) of an :class:`Assignment`.

    Attributes
    ----------
    room : str
    day : int
        Day index in the run (``n_days`` and above are look-ahead days).
    actual_index : int
        Pool index of the actual string.
    actual_space : str
    actual_date : str
        ISO date of the actual string.
    actual_source : str
    predicted_index : int or None
        Pool index of the prediction (``None`` only at 0 % when it is the actual).
    predicted_source : str
    target_error_pct : float
        Requested error [%].
    achieved_error_pct : float
        Distance prediction -> actual [%].
    """

    room: str
    day: int
    actual_index: int
    actual_space: str
    actual_date: str
    actual_source: str
    predicted_index: int | None
    predicted_source: str
    target_error_pct: float
    achieved_error_pct: float


@dataclass(frozen=True, eq=False)
class Assignment:
    """Actual and predicted sequences of one scenario (see :func:`build_assignment`).

    Attributes
    ----------
    actual, predicted : dict of str to numpy.ndarray
        Per room, ``uint8`` ``((n_days + lookahead_days) * 2880,)``.
    picks : tuple of Pick
        One per (day, room), day-major, rooms sorted.
    n_days, lookahead_days : int
    error_pct, tolerance_pct : float
    pattern_index, seed : int
    """

    actual: dict[str, np.ndarray]
    predicted: dict[str, np.ndarray]
    picks: tuple[Pick, ...]
    n_days: int
    lookahead_days: int
    error_pct: float
    tolerance_pct: float
    pattern_index: int
    seed: int


def eligible_actuals(
    pool: OccupancyPool,
    *,
    error_levels_pct: Sequence[float] = PAPER_ERROR_LEVELS_PCT,
    n_patterns: int = PAPER_N_PATTERNS,
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
    indices: Sequence[int] | np.ndarray | None = None,
) -> np.ndarray:
    """Real weekday strings that have ``n_patterns`` candidates at every error level.

    Parameters
    ----------
    pool : OccupancyPool
    error_levels_pct : sequence of float
        Levels the scenario will use [%] (0 needs no candidates).
    n_patterns : int
    tolerance_pct : float
    indices : sequence of int, optional
        Candidates for actual strings; default real weekdays with some occupancy.

    Returns
    -------
    numpy.ndarray
        Ascending pool indices. Pass them as ``actual_indices`` to
        :func:`build_assignment` so that every error level of the scenario uses the
        same actual strings.
    """
    idx = pool.real_weekday_indices(min_occupied_fraction=1e-9) if indices is None else np.asarray(indices)
    levels = [e for e in error_levels_pct if e != 0]
    if not levels:
        return np.asarray(idx, dtype=np.int64)
    counts = candidate_counts(pool.distances, idx, levels, tolerance_pct)
    return np.asarray(idx, dtype=np.int64)[(counts >= n_patterns).all(axis=1)]


def build_assignment(
    pool: OccupancyPool,
    rooms: Sequence[str],
    n_days: int,
    error_pct: float,
    pattern_index: int,
    seed: int,
    *,
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
    n_patterns: int = PAPER_N_PATTERNS,
    lookahead_days: int = 1,
    actual_indices: Sequence[int] | np.ndarray | None = None,
    replace: bool = False,
) -> Assignment:
    """Actual and erroneous predicted occupancy for every room and simulated day.

    Parameters
    ----------
    pool : OccupancyPool
        Strings and error matrix.
    rooms : sequence of str
        Room names (order does not matter: rooms are sorted).
    n_days : int
        Simulated days.
    error_pct : float
        Error level [%] (0 = perfect prediction).
    pattern_index : int
        Which of the ``n_patterns`` erroneous patterns, ``0 <= pattern_index < n_patterns``.
    seed : int
        Scenario seed (>= 0).
    tolerance_pct : float
        Window half-width [pp].
    n_patterns : int
        Patterns per (day, room, level) (paper: 15); picks are distinct across them.
    lookahead_days : int
        Extra days appended so that a 24-h forecast from the last simulated tick is
        covered (default 1).
    actual_indices : sequence of int, optional
        Pool indices the actual strings are drawn from; default the real weekdays with
        some occupancy (:meth:`OccupancyPool.real_weekday_indices`). See
        :func:`eligible_actuals`.
    replace : bool
        Passed to :func:`~thermalsim.occupancy.injection.patterns`.

    Returns
    -------
    Assignment

    Notes
    -----
    Actual strings: for day ``d`` a generator
    ``SeedSequence(seed, spawn_key=(2, d))`` permutes ``actual_indices``; the sorted
    rooms take its first elements (cycling if there are more rooms than strings), so
    rooms differ on a day whenever possible. This depends only on ``seed``, the day,
    the rooms and ``actual_indices`` — not on the error level or pattern — so every run
    of a scenario sees the same actual occupancy. Predictions: the actual string of
    (day, room) is its own reference (it is in the pool), and pattern ``pattern_index``
    of :func:`~thermalsim.occupancy.injection.patterns` is used.

    Raises
    ------
    NoCandidateError
        Some (day, room) has too few candidates at ``error_pct`` (message names it).
    """
    if n_days < 1 or lookahead_days < 0:
        raise ValueError("n_days must be >= 1 and lookahead_days >= 0")
    if not 0 <= pattern_index < n_patterns:
        raise ValueError(f"pattern_index must be in [0, {n_patterns})")
    if seed < 0:
        raise ValueError("seed must be >= 0")
    room_list = sorted(set(rooms))
    if not room_list or len(room_list) != len(rooms):
        raise ValueError("rooms must be non-empty and distinct")
    if actual_indices is None:
        act = pool.real_weekday_indices(min_occupied_fraction=1e-9)
    else:
        act = np.asarray(actual_indices, dtype=np.int64)
    if act.size == 0:
        raise ValueError("no strings to use as actual occupancy")
    if act.min() < 0 or act.max() >= len(pool):
        raise ValueError("actual_indices out of range of the pool")
    total_days = n_days + lookahead_days
    actual = {r: np.empty(total_days * SAMPLES_PER_DAY, dtype=np.uint8) for r in room_list}
    predicted = {r: np.empty(total_days * SAMPLES_PER_DAY, dtype=np.uint8) for r in room_list}
    picks: list[Pick] = []
    for day in range(total_days):
        rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(_PURPOSE_ASSIGN, day)))
        )
        order = act[rng.permutation(act.size)]
        sl = slice(day * SAMPLES_PER_DAY, (day + 1) * SAMPLES_PER_DAY)
        for k, room in enumerate(room_list):
            a_idx = int(order[k % order.size])
            a_day = pool.days[a_idx]
            try:
                inj = patterns(
                    pool.bits[a_idx], pool.bits, error_pct, n_patterns,
                    seed=seed, day=day, room=room, tolerance_pct=tolerance_pct,
                    replace=replace, pattern_indices=[pattern_index], matrix=pool.distances,
                    actual_index=a_idx,
                )[0]
            except NoCandidateError as exc:
                raise NoCandidateError(
                    exc.n_candidates, exc.needed, exc.error_pct, exc.tolerance_pct,
                    f"day {day} room {room!r} (actual: pool[{a_idx}] {a_day.space_id} "
                    f"{a_day.date.isoformat()})",
                ) from None
            actual[room][sl] = pool.bits[a_idx]
            predicted[room][sl] = inj.bits
            p_idx = inj.pool_index
            picks.append(
                Pick(
                    room=room, day=day, actual_index=a_idx, actual_space=a_day.space_id,
                    actual_date=a_day.date.isoformat(), actual_source=a_day.source,
                    predicted_index=p_idx,
                    predicted_source=pool.days[p_idx].source if p_idx is not None else a_day.source,
                    target_error_pct=float(error_pct),
                    achieved_error_pct=inj.achieved_error_pct,
                )
            )
    for arrays in (actual, predicted):
        for arr in arrays.values():
            arr.setflags(write=False)
    return Assignment(
        actual=actual, predicted=predicted, picks=tuple(picks), n_days=n_days,
        lookahead_days=lookahead_days, error_pct=float(error_pct),
        tolerance_pct=float(tolerance_pct), pattern_index=int(pattern_index), seed=int(seed),
    )
