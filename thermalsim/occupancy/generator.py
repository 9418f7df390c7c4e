"""Calibrated stochastic occupancy: the Page et al. (2008) presence model.

Real occupancy strings are few (the shipped data give 8 + 18 weekdays), so the pool for
the error matrix is grown with strings from a stochastic model calibrated on them and
always labelled as generated (``OccupancyDay.generated=True``, calibration files and
seed in ``source``).

Model [1]
---------
Presence ``X_t`` of one occupant is an inhomogeneous two-state Markov chain over the
30-s slots of a day. Its inputs are a presence-probability profile ``P(t)`` and a
mobility parameter ``mu`` = probability of a change / probability of no change,

    mu = (T01 + T10) / (T00 + T11)                                   [1]

Requiring the chain to keep the profile as its marginal,
``P(t+1) = P(t) T11(t) + (1 - P(t)) T01(t)``, gives

    T01(t) = (mu - 1)/(mu + 1) * P(t) + P(t+1)                       [1]
    T11(t) = (P(t) - 1)/P(t) * [(mu - 1)/(mu + 1) * P(t) + P(t+1)]
             + P(t+1)/P(t)                                           [1]

which simplifies to ``T11 = P(t+1) + (P(t) - 1) k`` with ``k = (mu - 1)/(mu + 1)``.
Where this leaves ``[0, 1]``, ``k`` is clipped for that step to the nearest feasible
value (Page et al. adapt ``mu`` at such steps); the marginal is still ``P(t)``
exactly. Optional long absences (after [1], simplified to whole days): at the
start of each present working day a long absence begins with probability
``long_absence_prob`` and lasts a geometric number of days with mean
``long_absence_mean_days``; those days are all zeros.

Calibration (:func:`fit_page_model`)
------------------------------------
* ``P(t)``: mean of the real strings per 30-s slot, smoothed by a centred moving
  average of ``smoothing_window_s`` (default 30 min; edges replicate the end values).
  ``mode="pooled"`` (Page et al.) uses this one profile for every generated day.
  ``mode="per_day"`` (an extension, not in [1]) keeps one smoothed profile per
  calibration day and lets each generated day use one of them at random: one pooled
  profile cannot reproduce the day-to-day variability of the real days (measured in
  ``docs/occupancy.md``: std of the occupied fraction 0.03 vs 0.08 real for UCI), and
  without it the pool lacks strings 15–20 % away from the real ones.
* ``mu``: chosen so that the model's expected number of state changes per day,
  ``E = sum_t [(1 - P_t) T01_t + P_t (1 - T11_t)]`` (averaged over the profiles),
  equals the mean observed number of changes per real day (moment matching on the
  transition counts; ``E`` is non-decreasing in ``mu``, solved by bisection). A
  pooled ratio estimate of the definition of ``mu`` would be dominated by the night's
  0->0 steps and underestimate daytime mobility.
* Long absences are off by default: the calibration sets (2–4 weeks) contain no
  absent weekday, so they cannot be estimated from them.

References
----------
[1] D. Page, D. Robinson, N. Morel, J.-L. Scartezzini, "A generalised stochastic model
    for the simulation of occupant presence", Energy and Buildings 40(2) (2008) 83–98.
    doi:10.1016/j.enbuild.2007.01.018
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from thermalsim.occupancy.strings import SAMPLES_PER_DAY, TICK_S, OccupancyDay

__all__ = [
    "ProfileMode",
    "PageModel",
    "fit_page_model",
    "page_transition_probabilities",
    "day_statistics",
    "compare_statistics",
    "format_statistics",
]

#: Day statistics compared between real and generated strings (docs/occupancy.md).
STATISTICS: tuple[str, ...] = ("transitions", "occupied_fraction", "arrival_h", "departure_h", "absences")

_GEN_START = _dt.date(2001, 1, 1)  # a Monday; generated days get synthetic weekday dates


def page_transition_probabilities(
    profile: np.ndarray, mobility: float
) -> tuple[np.ndarray, np.ndarray]:
    """Transition probabilities of the Page chain [1] with per-step clipping of ``k``.

    Parameters
    ----------
    profile : array_like
        ``(..., L)`` presence probability ``P(t)`` per slot, in ``[0, 1]``.
    mobility : float
        ``mu > 0`` [-] (``inf`` allowed).

    Returns
    -------
    T01, T11 : numpy.ndarray
        ``(..., L - 1)`` probability of being present at ``t + 1`` given absent /
        present at ``t``.
    """
    p = np.clip(np.asarray(profile, dtype=np.float64), 0.0, 1.0)
    if not mobility > 0:
        raise ValueError(f"mobility must be > 0, got {mobility}")
    k = 1.0 if math.isinf(mobility) else (mobility - 1.0) / (mobility + 1.0)
    p0, p1 = p[..., :-1], p[..., 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        # Feasible k so that T01 = p1 + p0 k and T11 = p1 + (p0 - 1) k lie in [0, 1].
        lo = np.maximum(
            np.where(p0 > 0, -p1 / p0, -np.inf),
            np.where(p0 < 1, -(1.0 - p1) / (1.0 - p0), -np.inf),
        )
        hi = np.minimum(
            np.where(p0 > 0, (1.0 - p1) / p0, np.inf),
            np.where(p0 < 1, p1 / (1.0 - p0), np.inf),
        )
    kt = np.clip(k, lo, hi)
    t01 = np.clip(p1 + p0 * kt, 0.0, 1.0)
    t11 = np.clip(p1 + (p0 - 1.0) * kt, 0.0, 1.0)
    return t01, t11


def _expected_changes(profiles: np.ndarray, mobility: float) -> float:
    """Expected state changes per day, averaged over the rows of ``profiles``."""
    t01, t11 = page_transition_probabilities(profiles, mobility)
    p0 = profiles[..., :-1]
    total = np.sum((1.0 - p0) * t01 + p0 * (1.0 - t11), axis=-1)
    return float(np.mean(total))


def _describe_seed(rng: np.random.Generator) -> str:
    seq = getattr(rng.bit_generator, "seed_seq", None) or getattr(
        rng.bit_generator, "_seed_seq", None
    )
    if isinstance(seq, np.random.SeedSequence):
        key = f" spawn_key={tuple(seq.spawn_key)}" if seq.spawn_key else ""
        return f"seed={seq.entropy}{key}"
    return "seed=unrecorded"


ProfileMode = Literal["pooled", "per_day"]


@dataclass(frozen=True, eq=False)
class PageModel:
    """A fitted Page et al. (2008) presence model (see the module docstring).

    Attributes
    ----------
    profiles : numpy.ndarray
        ``(k, 2880)`` presence-probability profiles ``P(t)`` per 30-s slot [-],
        read-only. ``k = 1`` for ``mode="pooled"`` (Page's model); one row per
        calibration day for ``mode="per_day"``.
    mobility : float
        ``mu`` per 30-s step [-], shared by all profiles.
    mode : {"pooled", "per_day"}
        How profiles are used: one pooled profile, or each generated day draws one of
        the ``k`` profiles uniformly at random.
    sources : tuple of str
        Calibration data (``OccupancyDay.source`` of the fitted days).
    n_calibration_days : int
        Number of days fitted.
    smoothing_window_s : float
        Moving-average window applied to the profile(s) [s].
    observed_changes_per_day : float
        Mean state changes per calibration day (the moment ``mu`` matches).
    long_absence_prob : float
        Probability that a long absence starts on a working day [-].
    long_absence_mean_days : float
        Mean length of a long absence [days].
    calibration_note : str
        How the calibration strings were prepared (e.g. the hold time); part of the
        generated days' ``source``.
    """

    profiles: np.ndarray
    mobility: float
    mode: ProfileMode
    sources: tuple[str, ...]
    n_calibration_days: int
    smoothing_window_s: float
    observed_changes_per_day: float
    long_absence_prob: float = 0.0
    long_absence_mean_days: float = 5.0
    calibration_note: str = ""

    def __post_init__(self) -> None:
        prof = np.array(self.profiles, dtype=np.float64, ndmin=2)
        if prof.ndim != 2 or prof.shape[1] != SAMPLES_PER_DAY or prof.shape[0] < 1:
            raise ValueError(f"profiles must be (k, {SAMPLES_PER_DAY})")
        if prof.min() < 0 or prof.max() > 1:
            raise ValueError("profiles must lie in [0, 1]")
        if self.mode not in ("pooled", "per_day"):
            raise ValueError(f"mode must be 'pooled' or 'per_day', got {self.mode!r}")
        if self.mode == "pooled" and prof.shape[0] != 1:
            raise ValueError("mode='pooled' takes exactly one profile")
        if not self.mobility > 0:
            raise ValueError(f"mobility must be > 0, got {self.mobility}")
        if not 0.0 <= self.long_absence_prob <= 1.0:
            raise ValueError("long_absence_prob must be in [0, 1]")
        if self.long_absence_mean_days < 1.0:
            raise ValueError("long_absence_mean_days must be >= 1")
        prof.setflags(write=False)
        object.__setattr__(self, "profiles", prof)

    @property
    def profile(self) -> np.ndarray:
        """``(2880,)`` mean presence probability over the profiles [-]."""
        return self.profiles.mean(axis=0)

    def transition_probabilities(self) -> tuple[np.ndarray, np.ndarray]:
        """``(T01, T11)``, each ``(k, 2879)`` (see :func:`page_transition_probabilities`)."""
        return page_transition_probabilities(self.profiles, self.mobility)

    def expected_changes_per_day(self) -> float:
        """Expected number of state changes in one day under the model [-]."""
        return _expected_changes(self.profiles, self.mobility)

    @property
    def label(self) -> str:
        """Model tag used in generated days' ``source``."""
        return "page2008" if self.mode == "pooled" else "page2008-perday"

    def generate(
        self,
        n_days: int,
        rng: np.random.Generator,
        space_prefix: str = "gen",
        *,
        n_spaces: int = 1,
        start_date: _dt.date = _GEN_START,
        chunk_steps: int = 64,
    ) -> list[OccupancyDay]:
        """Draw occupancy strings from the model.

        Parameters
        ----------
        n_days : int
            Consecutive working days per generated space.
        rng : numpy.random.Generator
            Source of randomness; the same generator state gives the same strings.
        space_prefix : str
            Generated spaces are named ``f"{space_prefix}-{s:04d}"``.
        n_spaces : int
            Number of independent generated occupants.
        start_date : datetime.date
            First synthetic date; days are consecutive weekdays from it (a weekend start
            moves to the next Monday).
        chunk_steps : int
            Time steps of uniforms drawn per call (memory ``8 * chunk_steps * n`` bytes).

        Returns
        -------
        list of OccupancyDay
            ``n_spaces * n_days`` days, space by space, ``generated=True``,
            ``observed_fraction=1``, ``source="generated:<label> calibrated on <files>
            seed=<entropy> [spawn_key=...]"`` with label ``page2008`` (pooled) or
            ``page2008-perday``.

        Notes
        -----
        Vectorised across all person-days (one loop over the 2879 time steps); 10 000
        person-days take well under a second. Draw order: profile choice (per_day
        only), initial states, chain uniforms, long absences (if enabled).
        """
        if n_days < 0 or n_spaces < 0:
            raise ValueError("n_days and n_spaces must be >= 0")
        total = n_days * n_spaces
        if total == 0:
            return []
        t01, t11 = self.transition_probabilities()
        t01_t = np.ascontiguousarray(t01.T)            # (2879, k)
        delta_t = np.ascontiguousarray((t11 - t01).T)  # (2879, k)
        k = self.profiles.shape[0]
        choice = rng.integers(0, k, total) if k > 1 else np.zeros(total, dtype=np.int64)
        states = np.empty((SAMPLES_PER_DAY, total), dtype=np.uint8)  # time-major
        state = rng.random(total) < self.profiles[choice, 0]
        states[0] = state
        n_steps = SAMPLES_PER_DAY - 1
        for c0 in range(0, n_steps, chunk_steps):
            c1 = min(n_steps, c0 + chunk_steps)
            u = rng.random((c1 - c0, total))
            for t in range(c0, c1):
                if k == 1:
                    p = t01_t[t, 0] + delta_t[t, 0] * state
                else:
                    p = t01_t[t][choice] + delta_t[t][choice] * state
                state = u[t - c0] < p
                states[t + 1] = state
        bits = np.ascontiguousarray(states.T).reshape(n_spaces, n_days, SAMPLES_PER_DAY)
        if self.long_absence_prob > 0.0:
            remaining = np.zeros(n_spaces, dtype=np.int64)
            p_end = 1.0 / self.long_absence_mean_days
            for d in range(n_days):
                start = (remaining == 0) & (rng.random(n_spaces) < self.long_absence_prob)
                remaining[start] = rng.geometric(p_end, size=int(start.sum()))
                absent = remaining > 0
                bits[absent, d, :] = 0
                remaining[absent] -= 1
        note = f" ({self.calibration_note})" if self.calibration_note else ""
        source = (
            f"generated:{self.label} calibrated on {'+'.join(self.sources)}{note} "
            f"{_describe_seed(rng)}"
        )
        day = start_date
        while day.weekday() >= 5:
            day += _dt.timedelta(days=1)
        dates = []
        for _ in range(n_days):
            dates.append(day)
            day += _dt.timedelta(days=3 if day.weekday() == 4 else 1)
        out: list[OccupancyDay] = []
        for s in range(n_spaces):
            space = f"{space_prefix}-{s:04d}"
            for d in range(n_days):
                out.append(OccupancyDay(space, dates[d], bits[s, d], source, True, 1.0))
        return out


def _smooth(raw: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average along the last axis, edges replicated."""
    if width <= 1:
        return raw.copy()
    half = width // 2
    padded = np.concatenate(
        (np.repeat(raw[..., :1], half, axis=-1), raw, np.repeat(raw[..., -1:], half, axis=-1)),
        axis=-1,
    )
    csum = np.concatenate((np.zeros(raw.shape[:-1] + (1,)), np.cumsum(padded, axis=-1)), axis=-1)
    return (csum[..., width:] - csum[..., :-width]) / width


def fit_page_model(
    days: Sequence[OccupancyDay],
    *,
    mode: ProfileMode = "pooled",
    smoothing_window_s: float = 1800.0,
    long_absence_prob: float = 0.0,
    long_absence_mean_days: float = 5.0,
    calibration_note: str = "",
) -> PageModel:
    """Fit a :class:`PageModel` to real occupancy strings (see the module docstring).

    Parameters
    ----------
    days : sequence of OccupancyDay
        Calibration days, fully observed; normally one source's weekdays with some
        occupancy, from :func:`~thermalsim.occupancy.pool.select_days`.
    mode : {"pooled", "per_day"}
        ``"pooled"``: Page et al.'s model, one profile = smoothed mean of the days.
        ``"per_day"``: one smoothed profile per calibration day; each generated day
        uses one of them at random (a hierarchical extension that keeps the real
        day-to-day variability, which one pooled profile cannot produce).
    smoothing_window_s : float
        Centred moving-average window for the profile(s) [s]; rounded to an odd number
        of 30-s slots. 0 disables smoothing.
    long_absence_prob, long_absence_mean_days : float
        Long-absence parameters (not estimated; see the module docstring).
    calibration_note : str
        How the calibration strings were prepared (e.g. ``"hold 1200 s"``); recorded in
        every generated day's ``source``.

    Returns
    -------
    PageModel
    """
    days = list(days)
    if not days:
        raise ValueError("fit_page_model needs at least one day")
    if mode not in ("pooled", "per_day"):
        raise ValueError(f"mode must be 'pooled' or 'per_day', got {mode!r}")
    for d in days:
        if d.observed_fraction < 1.0:
            raise ValueError(
                f"{d.space_id} {d.date}: observed fraction {d.observed_fraction:.3f} < 1; "
                "gap slots would be fitted as absence (filter with select_days)"
            )
    x = np.stack([d.bits for d in days]).astype(np.float64)
    width = (int(round(smoothing_window_s / TICK_S)) | 1) if smoothing_window_s > 0 else 1
    raw = x.mean(axis=0, keepdims=True) if mode == "pooled" else x
    profiles = np.clip(_smooth(raw, width), 0.0, 1.0)
    observed = float(np.abs(np.diff(x, axis=1)).sum(axis=1).mean())
    # Moment matching on k = (mu - 1)/(mu + 1) in (-1, 1); E(k) is non-decreasing.
    lo, hi = -1.0 + 1e-12, 1.0 - 1e-12

    def changes(k: float) -> float:
        return _expected_changes(profiles, (1.0 + k) / (1.0 - k))

    if observed <= changes(lo):
        k = lo
    elif observed >= changes(hi):
        k = hi
    else:
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if changes(mid) < observed:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-13:
                break
        k = 0.5 * (lo + hi)
    sources = tuple(dict.fromkeys(s for d in days for s in d.source.split("+")))
    return PageModel(
        profiles=profiles,
        mobility=(1.0 + k) / (1.0 - k),
        mode=mode,
        sources=sources,
        n_calibration_days=len(days),
        smoothing_window_s=float(width * TICK_S) if width > 1 else 0.0,
        observed_changes_per_day=observed,
        long_absence_prob=long_absence_prob,
        long_absence_mean_days=long_absence_mean_days,
        calibration_note=calibration_note,
    )


# ------------------------------------------------------------------------ statistics


def day_statistics(bits: np.ndarray, *, min_absence_s: float = 0.0) -> dict[str, np.ndarray]:
    """Per-day presence statistics of 30-s strings.

    Parameters
    ----------
    bits : array_like
        ``(n, 2880)`` 0/1.
    min_absence_s : float
        Count only absences at least this long [s] (0: every internal run of zeros).

    Returns
    -------
    dict of numpy.ndarray, each ``(n,)``
        ``arrival_h``: start of the first occupied slot [h after midnight], NaN on
        empty days; ``departure_h``: end of the last occupied slot [h], NaN on empty
        days; ``occupied_fraction``: occupied share of the 24 h [-]; ``absences``:
        runs of zeros between arrival and departure of at least ``min_absence_s``;
        ``transitions``: state changes (0->1 and 1->0) in the day [-].
    """
    x = np.asarray(bits).astype(np.int8)
    if x.ndim != 2:
        raise ValueError("bits must be (n, L)")
    n, length = x.shape
    any_occ = x.any(axis=1)
    first = np.argmax(x, axis=1)
    last = length - 1 - np.argmax(x[:, ::-1], axis=1)
    arrival = np.where(any_occ, first * TICK_S / 3600.0, np.nan)
    departure = np.where(any_occ, (last + 1) * TICK_S / 3600.0, np.nan)
    d = np.diff(x, axis=1)
    fr, fc = np.nonzero(d == -1)  # fall: slot fc + 1 is the first zero of a run
    rr, rc = np.nonzero(d == 1)   # rise: slot rc + 1 is the first one of a run
    # Drop each row's arrival rise (row starts with 0) and departure fall (ends with 0).
    keep_r = np.ones(rr.size, dtype=bool)
    if rr.size:
        rows_r, first_r = np.unique(rr, return_index=True)
        drop = first_r[x[rows_r, 0] == 0]
        keep_r[drop] = False
    keep_f = np.ones(fr.size, dtype=bool)
    if fr.size:
        rows_f, last_f = np.unique(fr[::-1], return_index=True)
        last_f = fr.size - 1 - last_f
        drop = last_f[x[rows_f, -1] == 0]
        keep_f[drop] = False
    fr, fc, rr, rc = fr[keep_f], fc[keep_f], rr[keep_r], rc[keep_r]
    if fr.size != rr.size or np.any(fr != rr):  # pragma: no cover - internal invariant
        raise AssertionError("unpaired absence runs")
    length_slots = rc - fc
    min_slots = max(1, math.ceil(min_absence_s / TICK_S - 1e-9))
    absences = np.bincount(fr[length_slots >= min_slots], minlength=n)
    return {
        "arrival_h": arrival,
        "departure_h": departure,
        "occupied_fraction": x.mean(axis=1),
        "absences": absences.astype(np.float64),
        "transitions": np.abs(d).sum(axis=1).astype(np.float64),
    }


def compare_statistics(
    real: Sequence[OccupancyDay] | np.ndarray,
    generated: Sequence[OccupancyDay] | np.ndarray,
    *,
    min_absence_s: float = 0.0,
) -> dict[str, dict[str, float]]:
    """Mean and standard deviation of day statistics for real and generated strings.

    Parameters
    ----------
    real, generated : sequence of OccupancyDay or ``(n, 2880)`` array
        The two sets.
    min_absence_s : float
        See :func:`day_statistics`.

    Returns
    -------
    dict
        ``{metric: {"real_mean", "real_std", "real_n", "generated_mean",
        "generated_std", "generated_n"}}`` for metrics ``transitions``, ``arrival_h``,
        ``departure_h``, ``occupied_fraction``, ``absences``. Standard deviations are sample (ddof=1);
        arrival and departure use only days with occupancy (``*_n`` says how many).
    """

    def as_array(x: Sequence[OccupancyDay] | np.ndarray) -> np.ndarray:
        if isinstance(x, np.ndarray):
            return x
        return np.stack([d.bits for d in x]) if len(x) else np.zeros((0, SAMPLES_PER_DAY))

    out: dict[str, dict[str, float]] = {}
    stats = {
        "real": day_statistics(as_array(real), min_absence_s=min_absence_s),
        "generated": day_statistics(as_array(generated), min_absence_s=min_absence_s),
    }
    for metric in STATISTICS:
        row: dict[str, float] = {}
        for name, s in stats.items():
            v = s[metric][~np.isnan(s[metric])]
            row[f"{name}_mean"] = float(v.mean()) if v.size else math.nan
            row[f"{name}_std"] = float(v.std(ddof=1)) if v.size > 1 else math.nan
            row[f"{name}_n"] = float(v.size)
        out[metric] = row
    return out


def format_statistics(stats: dict[str, dict[str, float]]) -> str:
    """A :func:`compare_statistics` result as a Markdown table."""
    labels = {
        "transitions": "transitions per day [-]",
        "arrival_h": "arrival [h]",
        "departure_h": "departure [h]",
        "occupied_fraction": "occupied fraction [-]",
        "absences": "absences per day [-]",
    }
    lines = [
        "| statistic | real mean | real std | generated mean | generated std | n real / gen |",
        "|---|---|---|---|---|---|",
    ]
    for metric, row in stats.items():
        lines.append(
            f"| {labels.get(metric, metric)} | {row['real_mean']:.3f} | {row['real_std']:.3f} "
            f"| {row['generated_mean']:.3f} | {row['generated_std']:.3f} "
            f"| {int(row['real_n'])} / {int(row['generated_n'])} |"
        )
    return "\n".join(lines)
