"""Occupancy strings: one day of one space as 2880 samples of 30 s (paper §4.2).

An *occupancy string* (paper, "Modeling Occupancy Prediction Errors") is the day of one
space as a sequence of 0 (unoccupied) and 1 (occupied). ThermalSim uses the paper's
30-s resolution: sample ``i`` covers ``[i*30, (i+1)*30)`` s after local midnight, so a
day has :data:`SAMPLES_PER_DAY` = 2880 samples.

This module holds the day record (:class:`OccupancyDay`), the string form
(:func:`to_string` / :func:`from_string`), the paper's 10-minute forecast rule
(:func:`forecast_10min`) and the resampling of irregular readings onto the 30-s grid
(:func:`resample_to_slots`).

Resampling rules (also in ``docs/occupancy.md``)
-------------------------------------------------
Readings are a step signal: each reading holds until the next one (zero-order hold).
For every 30-s slot ``[s, s + 30)``:

1. if one or more readings fall inside the slot, the slot is occupied if *any* of them is
   occupied (data finer than 30 s is reduced by "occupied if any sample occupied");
2. otherwise the slot takes the value of the last reading before it, *if* that reading
   still holds at ``s`` (data coarser than 30 s is repeated: 1-min data gives each
   reading twice);
3. a reading holds until the next reading when the two are at most ``max_gap_s`` apart
   (default :data:`DEFAULT_MAX_GAP_S` = 600 s: short gaps are bridged by holding the
   previous reading); across a longer gap, and after the last reading, it holds for one
   nominal sampling period only (the median interval between readings). Slots left
   uncovered are *gaps*: their bit is 0 and they are reported, never silently filled.

References
----------
[1] M. Jain, R. K. Kalaimani, S. Keshav, C. Rosenberg, "Using personal environmental
    comfort systems to mitigate the impact of occupancy prediction errors on HVAC
    performance", Energy Informatics 1:60 (2018). doi:10.1186/s42162-018-0065-x
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "TICK_S",
    "SAMPLES_PER_DAY",
    "FORECAST_STEP_S",
    "TICKS_PER_FORECAST_STEP",
    "FORECAST_STEPS_PER_DAY",
    "DEFAULT_MAX_GAP_S",
    "OccupancyDay",
    "as_bits",
    "to_string",
    "from_string",
    "forecast_10min",
    "resample_to_slots",
    "gap_ranges",
    "format_gaps",
    "fill_short_absences",
    "change_quantum_slots",
]

TICK_S: int = 30
"""Length of one occupancy sample and of the simulator's base tick [s]."""

SAMPLES_PER_DAY: int = 2880
"""30-s samples in one day (86 400 s / 30 s)."""

FORECAST_STEP_S: int = 600
"""Length of one MPC forecast interval [s] (10 min, paper §4.2)."""

TICKS_PER_FORECAST_STEP: int = FORECAST_STEP_S // TICK_S
"""30-s samples in one 10-min forecast interval (20)."""

FORECAST_STEPS_PER_DAY: int = SAMPLES_PER_DAY // TICKS_PER_FORECAST_STEP
"""10-min forecast intervals in one day (144)."""

DEFAULT_MAX_GAP_S: float = 600.0
"""Longest interval between two readings that is bridged by holding the earlier
reading [s]. Longer intervals are reported as gaps. 10 min = one MPC forecast step, so a
held gap can change at most one 10-minute forecast value."""


def as_bits(values: object, *, name: str = "bits") -> np.ndarray:
    """Return ``values`` as a ``uint8`` array of 0/1, or raise ``ValueError``.

    Parameters
    ----------
    values : array_like
        Occupancy samples; bool, integer or float arrays holding only 0 and 1.
    name : str
        Name used in the error message.

    Returns
    -------
    numpy.ndarray
        ``uint8`` array with the shape of ``values`` (a new array unless ``values`` is
        already ``uint8``).
    """
    arr = np.asarray(values)
    if arr.dtype == np.uint8:
        out = arr
    elif arr.dtype == np.bool_:
        out = arr.astype(np.uint8)
    elif np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating):
        if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or infinite values; occupancy is 0 or 1")
        out = arr.astype(np.uint8)
        if not np.array_equal(out, arr):
            raise ValueError(f"{name} must contain only 0 and 1")
    else:
        raise ValueError(f"{name} must be a numeric or bool array, got dtype {arr.dtype}")
    if out.size and out.max(initial=0) > 1:
        raise ValueError(f"{name} must contain only 0 and 1")
    return out


@dataclass(frozen=True, eq=False)
class OccupancyDay:
    """One day of one space at 30-s resolution.

    Attributes
    ----------
    space_id : str
        The space (room, desk, generated occupant), e.g. ``"uci-occupancy-detection"``.
    date : datetime.date
        Local calendar date. The string starts at local midnight of this date.
    bits : numpy.ndarray
        ``uint8`` shape (2880,), 0/1; sample ``i`` covers ``[i*30, (i+1)*30)`` s after
        local midnight. Slots inside a gap are 0. Stored read-only.
    source : str
        Where the day comes from: data file(s), e.g.
        ``"uci-occupancy-detection/datatraining.txt"``, or for generated days
        ``"generated:page2008 calibrated on <sources> seed=<n>"``.
    generated : bool
        ``True`` for days drawn from a stochastic model, ``False`` for measured days.
    observed_fraction : float
        Share of the 2880 slots covered by readings (after bridging short gaps) [-].
    gaps : tuple of (int, int)
        Uncovered periods as ``(start_s, end_s)`` seconds after local midnight,
        half-open, multiples of 30 s. Empty when ``observed_fraction == 1``.
    sampling_period_s : float
        Nominal sampling period of the source the day was read from [s] (median interval
        between readings; 30 for generated days). Data coarser than 30 s are repeated onto
        the 30-s grid, so the string cannot change state between two readings.

    Notes
    -----
    Equality is identity (``eq=False``): compare ``bits`` with ``numpy.array_equal``.
    """

    space_id: str
    date: _dt.date
    bits: np.ndarray
    source: str
    generated: bool
    observed_fraction: float
    gaps: tuple[tuple[int, int], ...] = field(default=())
    sampling_period_s: float = float(TICK_S)

    def __post_init__(self) -> None:
        bits = as_bits(self.bits, name="OccupancyDay.bits")
        if bits.shape != (SAMPLES_PER_DAY,):
            raise ValueError(
                f"OccupancyDay.bits must have shape ({SAMPLES_PER_DAY},), got {bits.shape}"
            )
        if not 0.0 <= float(self.observed_fraction) <= 1.0:
            raise ValueError(
                f"observed_fraction must be in [0, 1], got {self.observed_fraction}"
            )
        bits = np.array(bits, dtype=np.uint8, copy=True)
        bits.setflags(write=False)
        object.__setattr__(self, "bits", bits)
        object.__setattr__(self, "observed_fraction", float(self.observed_fraction))
        object.__setattr__(self, "gaps", tuple((int(a), int(b)) for a, b in self.gaps))
        if not float(self.sampling_period_s) > 0:
            raise ValueError(f"sampling_period_s must be > 0, got {self.sampling_period_s}")
        object.__setattr__(self, "sampling_period_s", float(self.sampling_period_s))

    @property
    def occupied_fraction(self) -> float:
        """Share of the day's 30-s samples that are occupied [-]."""
        return float(self.bits.mean())

    @property
    def is_weekday(self) -> bool:
        """``True`` Monday to Friday."""
        return self.date.weekday() < 5

    def to_string(self) -> str:
        """The day as a string of 2880 characters ``'0'``/``'1'``."""
        return to_string(self.bits)

    def __repr__(self) -> str:
        return (
            f"OccupancyDay(space_id={self.space_id!r}, date={self.date.isoformat()}, "
            f"occupied={self.occupied_fraction:.3f}, observed={self.observed_fraction:.3f}, "
            f"generated={self.generated}, source={self.source!r})"
        )


def to_string(bits: np.ndarray) -> str:
    """Occupancy samples as a string of ``'0'`` and ``'1'``.

    Parameters
    ----------
    bits : array_like
        1-D 0/1 samples.

    Returns
    -------
    str
        One character per sample, e.g. ``"0011"``.
    """
    arr = as_bits(bits)
    if arr.ndim != 1:
        raise ValueError(f"to_string takes a 1-D array, got shape {arr.shape}")
    return (arr + ord("0")).tobytes().decode("ascii")


def from_string(text: str) -> np.ndarray:
    """Parse a string of ``'0'``/``'1'`` into a ``uint8`` array.

    Parameters
    ----------
    text : str
        Only the characters ``0`` and ``1`` (no separators).

    Returns
    -------
    numpy.ndarray
        ``uint8`` array of length ``len(text)``.
    """
    raw = np.frombuffer(text.encode("ascii", errors="replace"), dtype=np.uint8)
    bad = np.flatnonzero((raw != ord("0")) & (raw != ord("1")))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"occupancy string may contain only '0' and '1'; position {i} is {text[i]!r}"
        )
    return (raw - ord("0")).astype(np.uint8)


def forecast_10min(bits: np.ndarray) -> np.ndarray:
    """10-minute occupancy forecast from 30-s samples (paper §4.2, "Dataset").

    The paper's rule: "Mark a 10-minute interval unoccupied if all the 30-second
    instances indicate the room to be unoccupied, else mark the space as occupied" —
    i.e. each block of :data:`TICKS_PER_FORECAST_STEP` = 20 samples is reduced by
    logical OR.

    Parameters
    ----------
    bits : array_like
        0/1 samples at 30 s, shape ``(..., N)`` with ``N`` a multiple of 20: one day
        ``(2880,)``, many days ``(n, 2880)`` or a multi-day sequence ``(k*2880,)``.
        Block ``j`` covers samples ``[20 j, 20 (j + 1))``.

    Returns
    -------
    numpy.ndarray
        ``uint8`` shape ``(..., N // 20)`` (144 per day); 1 = occupied at least once.
    """
    arr = as_bits(bits)
    if arr.ndim == 0:
        raise ValueError("forecast_10min needs at least a 1-D array")
    n = arr.shape[-1]
    if n % TICKS_PER_FORECAST_STEP:
        raise ValueError(
            f"last axis has {n} samples, not a multiple of {TICKS_PER_FORECAST_STEP} "
            f"(one 10-min interval = {TICKS_PER_FORECAST_STEP} samples of {TICK_S} s)"
        )
    blocks = arr.reshape(arr.shape[:-1] + (n // TICKS_PER_FORECAST_STEP, TICKS_PER_FORECAST_STEP))
    return blocks.max(axis=-1).astype(np.uint8)


def resample_to_slots(
    times_s: np.ndarray,
    values: np.ndarray,
    n_slots: int,
    *,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    nominal_period_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Put irregular 0/1 readings on the 30-s grid (rules in the module docstring).

    Parameters
    ----------
    times_s : array_like of float
        Reading times [s] relative to the start of slot 0 (local midnight of the first
        day), strictly increasing. Readings before slot 0 only act by holding into
        it; readings after the last slot are ignored.
    values : array_like
        0/1 reading values, same length as ``times_s``.
    n_slots : int
        Number of 30-s slots to produce.
    max_gap_s : float
        Longest interval between consecutive readings bridged by holding [s].
    nominal_period_s : float, optional
        How long a reading holds after the last reading or before a long gap [s].
        Default: median interval between readings (30 s if there is only one reading).

    Returns
    -------
    bits : numpy.ndarray
        ``uint8`` (n_slots,), 0 in gap slots.
    observed : numpy.ndarray
        ``bool`` (n_slots,), ``False`` in gap slots.
    """
    t = np.asarray(times_s, dtype=np.float64)
    v = as_bits(values, name="values")
    if t.ndim != 1 or t.shape != v.shape:
        raise ValueError("times_s and values must be 1-D arrays of the same length")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("times_s must be strictly increasing")
    if n_slots < 0:
        raise ValueError("n_slots must be >= 0")
    bits = np.zeros(n_slots, dtype=np.uint8)
    observed = np.zeros(n_slots, dtype=bool)
    if t.size == 0 or n_slots == 0:
        return bits, observed
    dt = np.diff(t)
    if nominal_period_s is None:
        nominal_period_s = float(np.median(dt)) if dt.size else float(TICK_S)
    if nominal_period_s > max_gap_s:
        raise ValueError(
            f"sampling period {nominal_period_s:g} s exceeds max_gap_s={max_gap_s:g} s: "
            "every interval would be a gap; pass a larger max_gap_s"
        )
    # Rule 1: slots that contain readings -> OR of those readings.
    slot_of = np.floor(t / TICK_S).astype(np.int64)
    inside = (slot_of >= 0) & (slot_of < n_slots)
    np.maximum.at(bits, slot_of[inside], v[inside])
    observed[slot_of[inside]] = True
    # Rules 2-3: the other slots hold the last earlier reading while it is valid.
    hold_end = np.empty_like(t)
    hold_end[:-1] = np.where(dt <= max_gap_s, t[1:], t[:-1] + nominal_period_s)
    hold_end[-1] = t[-1] + nominal_period_s
    starts = np.arange(n_slots, dtype=np.float64) * TICK_S
    last = np.searchsorted(t, starts, side="left") - 1  # last reading strictly before s
    held = (~observed) & (last >= 0)
    held_idx = np.flatnonzero(held)
    ok = starts[held_idx] < hold_end[last[held_idx]]
    held_idx = held_idx[ok]
    bits[held_idx] = v[last[held_idx]]
    observed[held_idx] = True
    return bits, observed


def gap_ranges(observed: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Uncovered periods of one day as ``(start_s, end_s)`` after midnight [s].

    Parameters
    ----------
    observed : array_like of bool
        Coverage of each 30-s slot (``False`` = gap).

    Returns
    -------
    tuple of (int, int)
        Maximal runs of gap slots, half-open ``[start_s, end_s)``.
    """
    obs = np.asarray(observed, dtype=bool)
    gap = np.concatenate(([False], ~obs, [False])).astype(np.int8)
    edges = np.diff(gap)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return tuple((int(a) * TICK_S, int(b) * TICK_S) for a, b in zip(starts, ends))


def format_gaps(gaps: tuple[tuple[int, int], ...]) -> str:
    """Gaps as ``"HH:MM:SS-HH:MM:SS, ..."`` (local time of day) for messages."""

    def hms(s: int) -> str:
        return f"{s // 3600:02d}:{(s % 3600) // 60:02d}:{s % 60:02d}"

    return ", ".join(f"{hms(a)}-{hms(b)}" for a, b in gaps) or "none"


def fill_short_absences(
    bits: np.ndarray, min_absence_s: float, *, observed: np.ndarray | None = None
) -> np.ndarray:
    """Motion-sensor hold time: absences shorter than ``min_absence_s`` count as occupied.

    A passive-infrared (PIR) sensor reports motion, not presence: a seated occupant reads
    as minutes of "absence". The usual treatment is a hold (time delay): a run of
    unoccupied samples that lies *between* two occupied samples and is shorter than the
    hold is set to occupied. Arrival and departure are unchanged (unlike a sensor's
    off-delay, which would also extend the last occupied run by the delay).

    Parameters
    ----------
    bits : array_like
        0/1 samples at 30 s, 1-D (one day or a multi-day series).
    min_absence_s : float
        Hold time [s]: absences strictly shorter than this are filled; 0 returns a copy.
    observed : array_like of bool, optional
        Coverage of each sample; an absence touching an unobserved sample is a gap, not
        an absence, and is never filled.

    Returns
    -------
    numpy.ndarray
        ``uint8`` copy of ``bits`` with the short absences filled.
    """
    x = np.array(as_bits(bits, name="bits"), dtype=np.uint8, copy=True)
    if x.ndim != 1:
        raise ValueError(f"fill_short_absences takes a 1-D array, got shape {x.shape}")
    if min_absence_s < 0:
        raise ValueError(f"min_absence_s must be >= 0, got {min_absence_s}")
    n_min = int(np.ceil(min_absence_s / TICK_S - 1e-9))
    if n_min <= 1 or x.size < 3:
        return x
    zero = x == 0
    if observed is not None:
        obs = np.asarray(observed, dtype=bool)
        if obs.shape != x.shape:
            raise ValueError("observed must have the shape of bits")
        blocked = ~obs
    else:
        blocked = np.zeros(x.shape, dtype=bool)
    edges = np.diff(np.concatenate(([0], zero.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)      # first zero of each run
    ends = np.flatnonzero(edges == -1)       # one past its last zero
    interior = (starts > 0) & (ends < x.size)
    short = (ends - starts) < n_min
    if blocked.any():
        csum = np.concatenate(([0], np.cumsum(blocked)))
        touches_gap = (csum[ends] - csum[starts]) > 0
        # a run next to a gap is not bounded by observed occupancy either
        left = np.where(starts > 0, blocked[np.maximum(starts - 1, 0)], True)
        right = np.where(ends < x.size, blocked[np.minimum(ends, x.size - 1)], True)
        ok = ~(touches_gap | left | right)
    else:
        ok = np.ones(starts.size, dtype=bool)
    for a, b in zip(starts[interior & short & ok], ends[interior & short & ok]):
        x[a:b] = 1
    return x


def change_quantum_slots(bits: np.ndarray) -> int:
    """Largest number of 30-s slots ``q`` such that every state change falls on a multiple of ``q``.

    Strings read from data sampled every ``P`` seconds (aligned to midnight) change state
    only at multiples of ``P / 30`` slots, so the normalised Hamming distance between two
    such strings moves in steps of ``q / 2880`` — e.g. hourly data: ``q = 120``, steps of
    1/24 = 4.17 %. This decides which error levels real strings can reach at all.

    Parameters
    ----------
    bits : array_like
        ``(n, L)`` or ``(L,)`` 0/1 strings.

    Returns
    -------
    int
        ``q`` in slots (``L`` when no string changes state).
    """
    x = np.atleast_2d(as_bits(bits, name="bits"))
    length = x.shape[1]
    rows, cols = np.nonzero(np.diff(x.astype(np.int8), axis=1))
    positions = np.unique(cols + 1)          # slot index where the new state starts
    return int(np.gcd.reduce(np.concatenate((positions, [length])).astype(np.int64)))
