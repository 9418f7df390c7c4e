"""KPIs of ThermalSim runs: energy (Eq. 10), PMV (Eq. 11), discomfort (Eqs. 12-13), degree-hours,
robustness across runs (Eq. 14). The specification is docs/kpis.md; this module implements it.

Pure functions on arrays come first; :class:`KpiAccumulator` turns a run (or consecutive
slices of it) into the stable-key KPI dict; :func:`compute_kpis` is the one-pass form.

References
----------
[1] M. Jain, R. K. Kalaimani, S. Keshav, C. Rosenberg, "Using personal environmental comfort
    systems to mitigate the impact of occupancy prediction errors on HVAC performance",
    Energy Informatics 1:60 (2018), §4.4, Eqs. 10-14 (equation numbers as in the published article; the
    LaTeX labels are eq:energy, eq:pmv, eq:dc, eq:dcp, eq:robust). doi:10.1186/s42162-018-0065-5
[2] BOPTEST core KPIs (tdis: degree-hours of discomfort, K h per zone).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from thermalsim.metrics.iso import CATEGORY_B_PMV, IsoAssumptions, IsoPmvResult, iso_band_bounds, iso_pmv_of
from thermalsim.metrics import registry as _registry
from thermalsim.metrics.registry import ISO_REASONS, Ctx, KpiSpec, WindowStats, expand_keys, kpi_unit
from thermalsim.physics import power as _power
from thermalsim.physics.comfort import P1, linear_pmv
from thermalsim.recording.rundata import RunData

__all__ = [
    "energy_kwh", "daily_energy_kwh", "pmv_series", "discomfort_series", "discomfort_pct",
    "discomfort_degree_hours", "within_limits", "robustness_pct", "spread_std", "robustness_summary",
    "tolerance_suffix", "KpiAccumulator", "compute_kpis", "kpi_unit", "slice_run", "warmup_days_of",
    "DEFAULT_TOLERANCES_K", "ROOM_ID_PATTERN", "ComfortSeries", "comfort_series", "room_limits_of",
    "iso_discomfort_kpis", "DEFAULT_ROOM_LIMITS_C",
]

#: Tolerances [K] reported by default: every miss (0) and misses larger than 0.01 K (docs/kpis.md §3.3).
DEFAULT_TOLERANCES_K: tuple[float, ...] = (0.0, 0.01)
ROOM_ID_PATTERN = re.compile(r"^[A-Za-z0-9_-]+$")
_RESERVED_ROOM_IDS = {"pooled", "iso"}


# ---------------------------------------------------------------------------------------------
# energy, Eq. 10

def energy_kwh(power_kw: ArrayLike, tick_s: float) -> float:
    """Energy E = sum_k P(k) tau / 3600, Eq. 10 in [1].

    Parameters
    ----------
    power_kw : power over each tick [kW], one value per tick
    tick_s : tick length tau [s]

    Returns
    -------
    energy [kWh] (0 for an empty array)

    Raises
    ------
    ValueError if a power value is NaN (never skipped).
    """
    p = np.asarray(power_kw, dtype=float)
    if np.isnan(p).any():
        raise ValueError(f"power_kw has {int(np.isnan(p).sum())} NaN values (first at index "
                         f"{int(np.flatnonzero(np.isnan(p.ravel()))[0])}); energy is undefined")
    return _power.energy_kwh(p, tick_s)


def daily_energy_kwh(power_kw: ArrayLike, tick_s: float, ticks_per_day: int) -> np.ndarray:
    """Energy of each day, Eq. 10 in [1] over consecutive blocks of ``ticks_per_day`` ticks [kWh].

    The array starts at a day boundary; if its length is not a multiple of ``ticks_per_day``
    the last entry is the energy of the remaining (partial) day.
    """
    p = np.asarray(power_kw, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"power_kw must be 1-D, got shape {p.shape}")
    if int(ticks_per_day) != ticks_per_day or ticks_per_day < 1:
        raise ValueError(f"ticks_per_day must be a positive integer, got {ticks_per_day!r}")
    n = int(ticks_per_day)
    return np.array([energy_kwh(p[i:i + n], tick_s) for i in range(0, p.size, n)], dtype=float)


# ---------------------------------------------------------------------------------------------
# comfort, Eqs. 11-13

def pmv_series(t_oc_c: ArrayLike, fan_speed_m_s: ArrayLike) -> np.ndarray:
    """Linear PMV P = P1 T_oc - P2 v_a + P3 v_a^2 - P4, Eq. 11 in [1] [-].

    Parameters
    ----------
    t_oc_c : occupied-region temperature [degC], any shape
    fan_speed_m_s : SPOT fan air speed at the occupant [m/s], broadcastable to t_oc_c
    """
    return linear_pmv(t_oc_c, fan_speed_m_s)


def discomfort_series(pmv: ArrayLike, pmv_low: ArrayLike, pmv_high: ArrayLike) -> np.ndarray:
    """Per-sample discomfort D = max(0, P_ll - P, P - P_ul), Eq. 12 in [1] [PMV units].

    ``pmv_low`` / ``pmv_high`` broadcast against ``pmv`` (e.g. shape (n_rooms,) against
    (n_ticks, n_rooms)). NaN PMV gives NaN.
    """
    p = np.asarray(pmv, dtype=float)
    lo = np.asarray(pmv_low, dtype=float)
    hi = np.asarray(pmv_high, dtype=float)
    if np.any(lo > hi):
        raise ValueError("pmv_low must not exceed pmv_high")
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.where(np.isnan(p), np.nan, d)


def _occupied_mask(occupied: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    o = np.asarray(occupied)
    if o.shape != shape:
        raise ValueError(f"occupied has shape {o.shape}, pmv has {shape}")
    if o.size and not np.isin(o, (0, 1)).all():
        raise ValueError("occupied must hold only 0/1 (or booleans)")
    return o.astype(bool)


def _checked_discomfort(pmv: ArrayLike, occupied: ArrayLike, pmv_low: ArrayLike,
                        pmv_high: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pmv, dtype=float)
    occ = _occupied_mask(occupied, p.shape)
    bad = occ & np.isnan(p)
    if bad.any():
        first = np.unravel_index(int(np.flatnonzero(bad.ravel())[0]), p.shape)
        raise ValueError(f"PMV is NaN at {int(bad.sum())} occupied samples (first at index {tuple(map(int, first))}); "
                         "discomfort is undefined there")
    return discomfort_series(p, pmv_low, pmv_high), occ


def discomfort_pct(pmv: ArrayLike, occupied: ArrayLike, pmv_low: ArrayLike, pmv_high: ArrayLike,
                   tolerance_k: float = 0.0, *, axis: int | None = None) -> float | np.ndarray:
    """Discomfort percentage, Eq. 13 in [1] [%].

    D% = 100 * #{occupied samples with D > P1 * tolerance_k} / #{occupied samples}

    Only ACTUAL occupancy counts (numerator and denominator). With ``tolerance_k`` = 0 a sample
    counts when D != 0 (Eq. 13 as printed); with tolerance_k > 0 only when PMV is outside the
    bounds by more than the PMV equivalent of tolerance_k kelvin, P1 * tolerance_k
    (docs/kpis.md §3.3).

    Parameters
    ----------
    pmv : PMV per sample [-], shape (n_ticks,) or (n_ticks, n_rooms)
    occupied : actual occupancy 0/1, same shape
    pmv_low, pmv_high : comfort bounds [-], broadcastable (e.g. (n_rooms,))
    tolerance_k : tolerance [K], >= 0
    axis : None pools every sample (all occupied room-samples together); 0 gives one value per
        room (per column)

    Returns
    -------
    float (axis=None) or (n_rooms,) array; NaN where there is no occupied sample.

    Raises
    ------
    ValueError if PMV is NaN at an occupied sample, occupancy is not 0/1 or tolerance_k < 0.
    """
    if not tolerance_k >= 0.0:
        raise ValueError(f"tolerance_k must be >= 0, got {tolerance_k!r}")
    d, occ = _checked_discomfort(pmv, occupied, pmv_low, pmv_high)
    miss = occ & (np.nan_to_num(d, nan=0.0) > P1 * tolerance_k)
    n_occ = occ.sum(axis=axis)
    n_miss = miss.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(n_occ > 0, 100.0 * n_miss / np.maximum(n_occ, 1), np.nan)
    return float(out) if axis is None else out


def discomfort_degree_hours(pmv: ArrayLike, occupied: ArrayLike, pmv_low: ArrayLike, pmv_high: ArrayLike,
                            tick_s: float, *, axis: int | None = None) -> float | np.ndarray:
    """Degree-hours of discomfort (BOPTEST-like tdis) [K h].

    tdis = sum over occupied samples of D / P1 * tick_s / 3600, with D of Eq. 12: the miss in
    kelvin of still-air-equivalent temperature, times the time it lasts. 0 when no sample is
    occupied. ``axis`` as in :func:`discomfort_pct`.
    """
    d, occ = _checked_discomfort(pmv, occupied, pmv_low, pmv_high)
    miss_k = np.where(occ, np.nan_to_num(d, nan=0.0), 0.0) / P1
    out = miss_k.sum(axis=axis) * float(tick_s) / 3600.0
    return float(out) if axis is None else np.asarray(out, dtype=float)


# ---------------------------------------------------------------------------------------------
# robustness, Eq. 14

def within_limits(energy_kwh_runs: ArrayLike, discomfort_pct_runs: ArrayLike, energy_ref_kwh: float,
                  discomfort_ref_pct: float, energy_tol_kwh: float = 20.0,
                  discomfort_tol_pp: float = 5.0) -> np.ndarray:
    """Per run: is |E - E_ref| <= energy_tol_kwh AND |D - D_ref| <= discomfort_tol_pp? (Eq. 14's test)

    Limits are inclusive. NaN energy -> outside. D and D_ref both NaN (no occupied sample in
    either) -> the comfort test passes; only one NaN -> outside.
    """
    e = np.asarray(energy_kwh_runs, dtype=float)
    d = np.asarray(discomfort_pct_runs, dtype=float)
    if e.shape != d.shape or e.ndim != 1:
        raise ValueError(f"energy and discomfort runs must be equal 1-D arrays, got {e.shape} and {d.shape}")
    if energy_tol_kwh < 0 or discomfort_tol_pp < 0:
        raise ValueError("tolerances must be >= 0")
    ok_e = np.abs(e - float(energy_ref_kwh)) <= energy_tol_kwh  # NaN compares False
    if math.isnan(float(discomfort_ref_pct)):
        ok_d = np.isnan(d)
    else:
        ok_d = np.abs(d - float(discomfort_ref_pct)) <= discomfort_tol_pp
    return ok_e & ok_d


def robustness_pct(energy_kwh_runs: ArrayLike, discomfort_pct_runs: ArrayLike, energy_ref_kwh: float,
                   discomfort_ref_pct: float, energy_tol_kwh: float = 20.0,
                   discomfort_tol_pp: float = 5.0) -> float:
    """Robustness, Eq. 14 in [1] [%]: share of the runs within the limits of the reference run.

    robust = 100 * #{i : |E_i - E_ref| <= 20 kWh and |D_i - D_ref| <= 5 pp} / #runs

    Parameters
    ----------
    energy_kwh_runs : energy of each erroneous-prediction run [kWh]
    discomfort_pct_runs : discomfort of each run [%]
    energy_ref_kwh, discomfort_ref_pct : the perfect-prediction run [kWh], [%]
    energy_tol_kwh : energy limit [kWh] (paper: 20)
    discomfort_tol_pp : discomfort limit [percentage points] (paper: "5 %")

    Returns
    -------
    robustness [%]; NaN for no runs.
    """
    ok = within_limits(energy_kwh_runs, discomfort_pct_runs, energy_ref_kwh, discomfort_ref_pct,
                       energy_tol_kwh, discomfort_tol_pp)
    return float("nan") if ok.size == 0 else 100.0 * float(ok.mean())


def spread_std(values: ArrayLike, ddof: int = 1) -> float:
    """Spread of a KPI over runs: standard deviation (sample, ddof=1, by default) [unit of values].

    NaN for fewer than ddof + 1 values; NaN values propagate (they are not skipped).
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.size <= ddof:
        return float("nan")
    return float(np.std(v, ddof=ddof))


def robustness_summary(energy_kwh_runs: ArrayLike, discomfort_pct_runs: ArrayLike, energy_ref_kwh: float,
                       discomfort_ref_pct: float, energy_tol_kwh: float = 20.0,
                       discomfort_tol_pp: float = 5.0) -> dict[str, float]:
    """Eq. 14 robustness plus spreads, with stable keys:

    ``robust_pct`` [%], ``n_runs``, ``ener_std_kwh`` and ``disc_std_pp`` (sample std over runs),
    ``ener_dev_mean_kwh`` and ``disc_dev_mean_pp`` (mean deviation from the reference).
    """
    e = np.asarray(energy_kwh_runs, dtype=float)
    d = np.asarray(discomfort_pct_runs, dtype=float)
    return {
        "robust_pct": robustness_pct(e, d, energy_ref_kwh, discomfort_ref_pct, energy_tol_kwh, discomfort_tol_pp),
        "n_runs": float(e.size),
        "ener_std_kwh": spread_std(e),
        "disc_std_pp": spread_std(d),
        "ener_dev_mean_kwh": float(np.mean(e - energy_ref_kwh)) if e.size else float("nan"),
        "disc_dev_mean_pp": float(np.mean(d - discomfort_ref_pct)) if d.size else float("nan"),
    }


# ---------------------------------------------------------------------------------------------
# run-level KPIs

def tolerance_suffix(tolerance_k: float) -> str:
    """Key suffix of a tolerance: "" for 0 K, "_tolNNN" with NNN hundredths of a kelvin (0.01 K -> "_tol001")."""
    hundredths = round(tolerance_k * 100.0)
    if tolerance_k < 0 or abs(tolerance_k * 100.0 - hundredths) > 1e-9:
        raise ValueError(f"tolerance {tolerance_k!r} K must be a non-negative multiple of 0.01 K")
    return "" if hundredths == 0 else f"_tol{hundredths:03d}"


def warmup_days_of(run: RunData) -> int:
    """Warm-up days recorded in a run's metadata: ``metadata["run"]["warmup_days"]`` (the parsed
    scenario) or ``metadata["warmup_days"]``; 0 if neither is present."""
    md = run.metadata or {}
    value: Any = None
    if isinstance(md.get("run"), dict) and "warmup_days" in md["run"]:
        value = md["run"]["warmup_days"]
    elif "warmup_days" in md:
        value = md["warmup_days"]
    if value is None:
        return 0
    if isinstance(value, bool) or int(value) != value or value < 0:
        raise ValueError(f"run {run.run_id}: warmup_days in the metadata must be a non-negative integer, got {value!r}")
    return int(value)


def slice_run(run: RunData, start: int, stop: int) -> RunData:
    """The ticks [start, stop) of a run as a RunData (for incremental KPIs); per-tick and
    per-(tick, room) arrays are sliced, everything else is shared."""
    sl = slice(int(start), int(stop))
    n = run.n_ticks
    changes: dict[str, Any] = {}
    for name, value in vars(run).items():
        if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n and name not in (
                "pmv_low", "pmv_high", "t_low_c", "t_high_c"):
            changes[name] = value[sl]
    changes["predicted_occupancy"] = {k: v for k, v in run.predicted_occupancy.items()
                                      if int(start) <= k < int(stop)}
    return replace(run, **changes)


#: status of a command whose solve a controller's wall-clock safety net stopped (protocols: AhuCommand.status)
WALLCLOCK_GUARD_STATUS = "wallclock-guard"


def wallclock_guard_commands(controller_status: Sequence[tuple[int, str, float]], first_tick: int,
                             last_tick: int) -> int:
    """Commands of ticks [first_tick, last_tick] whose values a wall-clock safety net decided.

    Such a command depends on the machine and its load, so a run with any is flagged
    (``ctrl_wallclock_guard_n`` > 0, docs/kpis.md §5): its recording is not reproducible."""
    return sum(1 for tick, status, _ in controller_status
               if status == WALLCLOCK_GUARD_STATUS and first_tick <= tick <= last_tick)


@dataclass(frozen=True)
class ComfortSeries:
    """The comfort of every (tick, room) sample, computed once per run and shared by the KPIs,
    the time-series table and the plot.

    pmv : (n_ticks, n_rooms) linear PMV, Eq. 11 in [1] [-]
    iso : ISO 7730 PMV of the same samples (None when not requested)
    """

    pmv: np.ndarray
    iso: IsoPmvResult | None = None


def comfort_series(run: RunData, iso: IsoAssumptions | None = None, *,
                   iso_bounds: tuple[np.ndarray, np.ndarray] | None = None) -> ComfortSeries:
    """Linear PMV (Eq. 11) and, with ``iso`` assumptions, the ISO 7730 PMV of a run's samples
    (``iso_bounds``: the band's ISO bounds when already computed)."""
    pmv = pmv_series(run.t_oc_c, run.fan_speed_m_s)
    iso_result = None
    if iso is not None:
        iso_result = iso_pmv_of(run.t_oc_c, run.fan_speed_m_s, run.t_low_c, run.t_high_c, iso, bounds=iso_bounds)
    return ComfortSeries(pmv, iso_result)


def room_limits_of(run: RunData) -> tuple[float, float]:
    """Room temperature limits [degC] of the run's building (all regions, always): from the
    scenario recorded in the run's metadata, else the building defaults (18, 28 degC)."""
    md = run.metadata or {}
    if "room_temp_min_c" in md and "room_temp_max_c" in md:
        return float(md["room_temp_min_c"]), float(md["room_temp_max_c"])
    text = md.get("scenario_toml")
    if isinstance(text, str) and text:
        from thermalsim.building import ConfigError
        from thermalsim.scenario import scenario_from_text
        try:
            b = scenario_from_text(text).building
            return float(b.room_temp_min_c), float(b.room_temp_max_c)
        except (ConfigError, ValueError, OSError):
            pass
    return DEFAULT_ROOM_LIMITS_C


#: Room temperature limits of the paper's MPC (all regions, always) [degC]; the building's own
#: limits are used when known (:func:`room_limits_of`).
DEFAULT_ROOM_LIMITS_C: tuple[float, float] = (18.0, 28.0)
#: Ticks per reduction chunk: sums are taken over aligned chunks of this many ticks (or the
#: largest divisor of a day's ticks), so a run sliced any way gives bit-identical KPIs.
CHUNK_TICKS = 120


class KpiAccumulator:
    """Run KPIs (docs/kpis.md; declared in :data:`thermalsim.metrics.registry.RUN_KPIS`) from
    consecutive slices of a run: incremental == batch, bit for bit.

    ``update(slice)`` takes a RunData over ticks [a, b) following the previous slice;
    ``result()`` returns the stable-key KPI dict of everything seen so far, ``notes()`` the
    reasons for NaN values and other remarks. Warm-up days (ticks with
    sim_time_s < warmup_days * 86400) are skipped. Per-tick quantities are buffered for at
    most one aligned chunk of ``CHUNK_TICKS`` ticks and reduced chunk by chunk, so the float
    sums do not depend on where the slices were cut.

    With ``iso`` (ISO 7730 assumptions) the ISO KPIs are accumulated too; ``room_limits_c``
    are the room limits [degC] whose excursions ``lim_viol_*`` measure.
    """

    def __init__(self, tick_s: int, room_ids: Sequence[str], pmv_low: ArrayLike, pmv_high: ArrayLike, *,
                 tolerances_k: Iterable[float] = DEFAULT_TOLERANCES_K, warmup_days: int = 0,
                 iso: IsoAssumptions | None = None, t_low_c: ArrayLike | None = None,
                 t_high_c: ArrayLike | None = None,
                 room_limits_c: tuple[float, float] = DEFAULT_ROOM_LIMITS_C):
        self.tick_s = int(tick_s)
        if self.tick_s <= 0 or 86400 % self.tick_s:
            raise ValueError(f"tick_s must divide a day, got {tick_s!r}")
        self.room_ids = tuple(room_ids)
        for r in self.room_ids:
            if not ROOM_ID_PATTERN.match(r) or r in _RESERVED_ROOM_IDS:
                raise ValueError(f"room id {r!r} cannot be used in KPI keys (need [A-Za-z0-9_-]+, not "
                                 f"{sorted(_RESERVED_ROOM_IDS)})")
        if len(set(self.room_ids)) != len(self.room_ids):
            raise ValueError(f"room ids are not unique: {self.room_ids}")
        n = len(self.room_ids)
        self.pmv_low = np.broadcast_to(np.asarray(pmv_low, dtype=float), (n,)).copy()
        self.pmv_high = np.broadcast_to(np.asarray(pmv_high, dtype=float), (n,)).copy()
        self.tolerances_k = tuple(float(t) for t in tolerances_k)
        self._suffixes = [tolerance_suffix(t) for t in self.tolerances_k]
        if len(set(self._suffixes)) != len(self._suffixes):
            raise ValueError(f"duplicate tolerances {self.tolerances_k}")
        if isinstance(warmup_days, bool) or int(warmup_days) != warmup_days or warmup_days < 0:
            raise ValueError(f"warmup_days must be a non-negative integer, got {warmup_days!r}")
        self.warmup_days = int(warmup_days)
        lo, hi = (float(v) for v in room_limits_c)
        if not lo < hi:
            raise ValueError(f"room limits must be increasing, got {room_limits_c!r}")
        self.room_limits_c = (lo, hi)
        self.iso = iso
        self._iso_bounds: tuple[np.ndarray, np.ndarray] | None = None
        if iso is not None:
            if t_low_c is None or t_high_c is None:
                raise ValueError("ISO KPIs need the still-air band t_low_c / t_high_c")
            self._t_band = (np.broadcast_to(np.asarray(t_low_c, float), (n,)).copy(),
                            np.broadcast_to(np.asarray(t_high_c, float), (n,)).copy())
            self._iso_bounds = iso_band_bounds(*self._t_band, iso)
        self._chunk = math.gcd(CHUNK_TICKS, self.ticks_per_day)
        self._days: dict[int, WindowStats] = {}
        self._buf: list[dict[str, np.ndarray]] = []
        self._buf_chunk: int | None = None
        self._buf_n = 0
        self._next_s: int | None = None
        self._n_seen = 0
        self._guard_commands = 0
        self._guard_commands = 0

    @classmethod
    def for_run(cls, run: RunData, *, tolerances_k: Iterable[float] = DEFAULT_TOLERANCES_K,
                warmup_days: int | None = None, iso: IsoAssumptions | None = None,
                room_limits_c: tuple[float, float] | None = None) -> "KpiAccumulator":
        """An accumulator matching ``run``'s rooms, bounds and tick (warm-up and room limits from
        its metadata unless given)."""
        wd = warmup_days_of(run) if warmup_days is None else warmup_days
        limits = room_limits_of(run) if room_limits_c is None else room_limits_c
        return cls(run.tick_s, run.room_ids, run.pmv_low, run.pmv_high, tolerances_k=tolerances_k, warmup_days=wd,
                   iso=iso, t_low_c=run.t_low_c, t_high_c=run.t_high_c, room_limits_c=limits)

    @property
    def ticks_per_day(self) -> int:
        return 86400 // self.tick_s

    @property
    def iso_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """ISO PMV of the band edges per room [-] (None without ISO KPIs)."""
        return self._iso_bounds

    # -- input -----------------------------------------------------------------------------
    def update(self, part: RunData, comfort: ComfortSeries | None = None) -> "KpiAccumulator":
        """Add the ticks of ``part`` (the next consecutive slice of the run). ``comfort`` is the
        part's PMV when the caller has it already (it is computed here otherwise). Returns self."""
        if part.tick_s != self.tick_s or tuple(part.room_ids) != self.room_ids:
            raise ValueError(f"slice of run {part.run_id} has tick_s={part.tick_s}, rooms={part.room_ids}; "
                             f"expected {self.tick_s}, {self.room_ids}")
        if not (np.allclose(part.pmv_low, self.pmv_low) and np.allclose(part.pmv_high, self.pmv_high)):
            raise ValueError(f"slice of run {part.run_id} has other comfort bounds than the accumulator")
        n = part.n_ticks
        if n == 0:
            return self
        ts = np.asarray(part.sim_time_s, dtype=np.int64)
        if np.any(np.diff(ts) != self.tick_s) or ts[0] % self.tick_s:
            raise ValueError(f"slice of run {part.run_id}: sim_time_s must be consecutive multiples of {self.tick_s} s")
        if self._next_s is not None and int(ts[0]) != self._next_s:
            raise ValueError(f"slice of run {part.run_id} starts at sim_time_s={int(ts[0])}, expected {self._next_s} "
                             "(slices must be consecutive, without gaps or overlaps)")
        if comfort is None:
            comfort = comfort_series(part, self.iso, iso_bounds=self._iso_bounds)
        if comfort.pmv.shape != (n, len(self.room_ids)):
            raise ValueError(f"slice of run {part.run_id}: PMV has shape {comfort.pmv.shape}, expected "
                             f"{(n, len(self.room_ids))}")
        if self.iso is not None and comfort.iso is None:
            raise ValueError("this accumulator computes ISO KPIs: the comfort series needs the ISO PMV")
        d, occ = _checked_discomfort(comfort.pmv, part.occupied, self.pmv_low, self.pmv_high)
        self._next_s = int(ts[-1]) + self.tick_s
        self._n_seen += n
        # counted over the whole run, warm-up included: it flags the run, not a day
        self._guard_commands += wallclock_guard_commands(part.controller_status, int(ts[0]) // self.tick_s,
                                                         int(ts[-1]) // self.tick_s)
        keep = ts >= self.warmup_days * 86400
        if not keep.any():
            return self
        rows = self._per_tick(part, d, occ, comfort)
        rows = {k: v[keep] for k, v in rows.items()}
        chunk_id = (ts[keep] // self.tick_s) // self._chunk
        bounds = np.flatnonzero(np.diff(chunk_id)) + 1
        for seg in np.split(np.arange(chunk_id.size), bounds):
            cid = int(chunk_id[seg[0]])
            if self._buf_chunk is not None and cid != self._buf_chunk:
                self._flush()
            self._buf.append({k: v[seg] for k, v in rows.items()})
            self._buf_chunk = cid
            self._buf_n += seg.size
            if self._buf_n == self._chunk:
                self._flush()
        return self

    def _per_tick(self, part: RunData, d: np.ndarray, occ: np.ndarray, comfort: ComfortSeries) -> dict[str, np.ndarray]:
        """Per-tick quantities the sums are made of (rows = ticks)."""
        ts = np.asarray(part.sim_time_s, dtype=np.int64)
        d = np.where(occ, np.nan_to_num(d, nan=0.0), 0.0)
        rows: dict[str, np.ndarray] = {
            "day": ts // 86400 - self.warmup_days,
            "power": np.column_stack([_checked(part.power_kw, "power_kw", part.run_id),
                                      _checked(part.heating_kw, "heating_kw", part.run_id),
                                      _checked(part.cooling_kw, "cooling_kw", part.run_id),
                                      _checked(part.fan_kw, "fan_kw", part.run_id),
                                      _checked(part.spot_heater_kw, "spot_heater_kw", part.run_id)]),
            "occ": occ,
            "miss": np.stack([occ & (d > P1 * tol) for tol in self.tolerances_k], axis=1),
            "miss_k": d / P1,
        }
        lo, hi = self.room_limits_c
        t_oc = np.asarray(part.t_oc_c, dtype=float)
        t_un = np.asarray(part.t_un_c, dtype=float)
        cold = np.maximum(lo - np.fmin(t_oc, t_un), 0.0)
        hot = np.maximum(np.fmax(t_oc, t_un) - hi, 0.0)
        rows["lim_k"] = np.nan_to_num(np.maximum(cold, hot), nan=0.0)
        if self.iso is not None and comfort.iso is not None:
            iso = comfort.iso
            lo_b, hi_b = self._iso_bounds  # type: ignore[misc]
            valid = occ & ~iso.invalid
            p = np.where(valid, iso.pmv, 0.0)
            rows["iso_valid"] = valid
            rows["iso_miss"] = valid & ((p < lo_b) | (p > hi_b))
            rows["iso_catb"] = valid & (np.abs(p) > CATEGORY_B_PMV)
            rows["iso_nan"] = occ & iso.invalid
            rows["iso_reason"] = np.stack([(iso.reasons[r] & occ).sum(axis=1) for r in ISO_REASONS], axis=1)
        return rows

    def _reduce(self, parts: list[dict[str, np.ndarray]]) -> dict[int, WindowStats]:
        """Sums of buffered rows, per day (a chunk never straddles a day)."""
        rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        out: dict[int, WindowStats] = {}
        for di in np.unique(rows["day"]):
            m = rows["day"] == di
            s = WindowStats(len(self.room_ids), len(self.tolerances_k))
            s.n_ticks = int(m.sum())
            s.power, s.heating, s.cooling, s.fan, s.spot = (float(v) for v in rows["power"][m].sum(axis=0))
            o = rows["occ"][m]
            s.occ = o.sum(axis=0).astype(np.int64)
            s.miss = rows["miss"][m].sum(axis=0).astype(np.int64)
            mk = rows["miss_k"][m]
            s.miss_k_ticks = mk.sum(axis=0)
            s.max_miss_k = float(mk[o].max()) if o.any() else float("nan")
            lk = rows["lim_k"][m]
            s.lim_k_ticks = lk.sum(axis=0)
            s.lim_max_k = float(lk.max()) if lk.size else 0.0
            if "iso_valid" in rows:
                s.iso_valid = rows["iso_valid"][m].sum(axis=0).astype(np.int64)
                s.iso_miss = rows["iso_miss"][m].sum(axis=0).astype(np.int64)
                s.iso_catb = rows["iso_catb"][m].sum(axis=0).astype(np.int64)
                s.iso_nan = rows["iso_nan"][m].sum(axis=0).astype(np.int64)
                s.iso_reason = rows["iso_reason"][m].sum(axis=0).astype(np.int64)
            out[int(di)] = s
        return out

    def _flush(self) -> None:
        if self._buf:
            for di, s in self._reduce(self._buf).items():
                self._days.setdefault(di, WindowStats(len(self.room_ids), len(self.tolerances_k))).add(s)
        self._buf, self._buf_chunk, self._buf_n = [], None, 0

    # -- results ---------------------------------------------------------------------------
    def _day_stats(self) -> dict[int, WindowStats]:
        """Per-day sums including the buffered partial chunk (the accumulator is not changed)."""
        days = {}
        for di, s in self._days.items():
            c = WindowStats(len(self.room_ids), len(self.tolerances_k))
            c.add(s)
            days[di] = c
        if self._buf:
            for di, s in self._reduce(self._buf).items():
                days.setdefault(di, WindowStats(len(self.room_ids), len(self.tolerances_k))).add(s)
        return days

    def _values(self, s: WindowStats, specs: Iterable[KpiSpec]) -> dict[str, tuple[float, KpiSpec, Ctx]]:
        tick_h = self.tick_s / 3600.0
        out: dict[str, tuple[float, KpiSpec, Ctx]] = {}
        for spec in specs:
            for key, ctx in expand_keys(spec, self.room_ids, self._suffixes):
                ctx = replace(ctx, tick_h=tick_h)
                out[key] = (float(spec.value(s, ctx)), spec, ctx)
        return out

    def _specs(self) -> list[KpiSpec]:
        return [s for s in _registry.RUN_KPIS if self.iso is not None or not s.needs_iso]

    def _evaluate(self) -> tuple[dict[str, tuple[float, KpiSpec, Ctx]], dict[int, WindowStats], WindowStats]:
        days = self._day_stats()
        tot = WindowStats(len(self.room_ids), len(self.tolerances_k))
        for di in sorted(days):
            tot.add(days[di])
        tot.guard_commands = self._guard_commands
        values = self._values(tot, self._specs())
        if len(days) > 1:
            daily = [s for s in self._specs() if s.per_day]
            for di in sorted(days):
                for key, v in self._values(days[di], daily).items():
                    values[f"day{di}_{key}"] = v
        return values, days, tot

    def result(self) -> dict[str, float]:
        """The KPI dict (docs/kpis.md) of the ticks seen so far."""
        return {k: v for k, (v, _, _) in self._evaluate()[0].items()}

    def units(self) -> dict[str, str]:
        """Unit of every key of :meth:`result`, from the declarations."""
        return {k: spec.unit for k, (_, spec, _) in self._evaluate()[0].items()}

    def notes(self) -> dict[str, str]:
        """Reasons for NaN KPIs and remarks (partial days, warm-up skipped)."""
        values, days, tot = self._evaluate()
        notes: dict[str, str] = {}
        for k, (v, spec, ctx) in values.items():
            if math.isnan(v):
                notes[k] = spec.nan_note(tot, ctx)
        for di, s in sorted(days.items()):
            if s.n_ticks < self.ticks_per_day:
                notes[f"day{di}"] = f"partial day: {s.n_ticks} of {self.ticks_per_day} ticks"
        if self.warmup_days:
            notes["warmup"] = f"the first {self.warmup_days} day(s) are warm-up and not evaluated"
        if self._n_seen == 0:
            notes["window"] = "no ticks"
        if self.iso is not None and tot.iso_nan.sum():
            n_nan, n_occ = int(tot.iso_nan.sum()), int(tot.occ.sum())
            why = ", ".join(f"{name}: {int(c)}" for name, c in zip(ISO_REASONS, tot.iso_reason) if c)
            notes["iso_nan_occ_samples"] = (f"{n_nan} of {n_occ} occupied samples have no ISO PMV (outside the "
                                            f"ISO 7730 limits; samples per failed limit: {why}); they are excluded "
                                            "from the disc_pct_iso_* KPIs")
        return notes


def _checked(values: ArrayLike, name: str, run_id: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if np.isnan(v).any():
        raise ValueError(f"run {run_id}: {name} has NaN values; energy is undefined")
    return v


def compute_kpis(run: RunData, *, warmup_days: int | None = None,
                 tolerances_k: Iterable[float] = DEFAULT_TOLERANCES_K) -> dict[str, float]:
    """All linear-PMV run KPIs of docs/kpis.md in one pass, keyed by stable short names.

    Parameters
    ----------
    run : the run's arrays
    warmup_days : days at the start not evaluated; default from the run's metadata
        (:func:`warmup_days_of`)
    tolerances_k : discomfort tolerances [K] (default 0 and 0.01 K)

    Returns
    -------
    dict of floats: ``ener_tot_kwh``, ``disc_pct_pooled``, ``disc_pct_pooled_tol001``,
    ``disc_pct_<room>``, ``tdis_kh``, ``lim_viol_kh``, ... (per-day ``day<d>_...`` when the
    window spans several days). NaN where undefined; :meth:`KpiAccumulator.notes` gives the
    reasons. The ISO KPIs need ``KpiAccumulator(..., iso=...)`` (the analyser's report).
    """
    return KpiAccumulator.for_run(run, tolerances_k=tolerances_k, warmup_days=warmup_days).update(run).result()


def iso_discomfort_kpis(run: RunData, iso: IsoPmvResult, *,
                        warmup_days: int | None = None) -> tuple[dict[str, float], dict[str, str]]:
    """The ISO-based KPIs of a run (docs/kpis.md §3.5) from its ISO PMV, and their notes."""
    acc = KpiAccumulator.for_run(run, warmup_days=warmup_days, iso=iso.assumptions)
    acc.update(run, ComfortSeries(pmv_series(run.t_oc_c, run.fan_speed_m_s), iso))
    suffixes = [tolerance_suffix(t) for t in acc.tolerances_k]
    keys = {k for s in _registry.RUN_KPIS if s.needs_iso for k, _ in expand_keys(s, run.room_ids, suffixes)}
    res = acc.result()
    notes = acc.notes()
    return {k: v for k, v in res.items() if k in keys}, {k: v for k, v in notes.items() if k in keys}
