"""KPIs of ThermalSim runs: energy (Eq. 10), PMV (Eq. 11), discomfort (Eqs. 12-13), degree-hours,
robustness across runs (Eq. 14). The specification is docs/kpis.md; this module implements it.

Pure functions on arrays come first; :class:`KpiAccumulator` turns a run (or consecutive
slices of it) into the stable-key KPI dict; :func:`compute_kpis` is the one-pass form.

References
----------
[1] M. Jain, R. K. Kalaimani, S. Keshav, C. Rosenberg, "Using personal environmental comfort
    systems to mitigate the impact of occupancy prediction errors on HVAC performance",
    Energy Informatics 1:60 (2018), §4.4, Eqs. 10-14 (equation numbers as in DESIGN.md; the
    LaTeX labels are eq:energy, eq:pmv, eq:dc, eq:dcp, eq:robust). doi:10.1186/s42162-018-0065-5
[2] BOPTEST core KPIs (tdis: degree-hours of discomfort, K h per zone).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from thermalsim.physics import power as _power
from thermalsim.physics.comfort import P1, linear_pmv
from thermalsim.recording.rundata import RunData

__all__ = [
    "energy_kwh", "daily_energy_kwh", "pmv_series", "discomfort_series", "discomfort_pct",
    "discomfort_degree_hours", "within_limits", "robustness_pct", "spread_std", "robustness_summary",
    "tolerance_suffix", "KpiAccumulator", "compute_kpis", "kpi_unit", "slice_run", "warmup_days_of",
    "DEFAULT_TOLERANCES_K", "ROOM_ID_PATTERN",
]

#: Tolerances [K] reported by default: every miss (0) and misses larger than 0.01 K (DESIGN.md §7.7).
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
    (DESIGN.md §7.7).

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


@dataclass
class _Stats:
    """Sufficient statistics of one day (or of a whole window)."""

    n_rooms: int
    n_tol: int
    n_ticks: int = 0
    power: float = 0.0
    heating: float = 0.0
    cooling: float = 0.0
    fan: float = 0.0
    spot: float = 0.0
    occ: np.ndarray = field(init=False)
    miss: np.ndarray = field(init=False)      # (n_tol, n_rooms)
    miss_k_ticks: np.ndarray = field(init=False)
    max_miss_k: float = float("nan")

    def __post_init__(self) -> None:
        self.occ = np.zeros(self.n_rooms, dtype=np.int64)
        self.miss = np.zeros((self.n_tol, self.n_rooms), dtype=np.int64)
        self.miss_k_ticks = np.zeros(self.n_rooms, dtype=float)

    def add(self, other: "_Stats") -> None:
        self.n_ticks += other.n_ticks
        self.power += other.power
        self.heating += other.heating
        self.cooling += other.cooling
        self.fan += other.fan
        self.spot += other.spot
        self.occ += other.occ
        self.miss += other.miss
        self.miss_k_ticks += other.miss_k_ticks
        seen = [v for v in (self.max_miss_k, other.max_miss_k) if not math.isnan(v)]
        self.max_miss_k = max(seen) if seen else float("nan")


class KpiAccumulator:
    """Run KPIs (docs/kpis.md) from consecutive slices of a run: incremental == batch.

    ``update(slice)`` takes a RunData over ticks [a, b) following the previous slice;
    ``result()`` returns the stable-key KPI dict of everything seen so far, ``notes()`` the
    reasons for NaN values and other remarks. Warm-up days (ticks with
    sim_time_s < warmup_days * 86400) are skipped.
    """

    def __init__(self, tick_s: int, room_ids: Sequence[str], pmv_low: ArrayLike, pmv_high: ArrayLike, *,
                 tolerances_k: Iterable[float] = DEFAULT_TOLERANCES_K, warmup_days: int = 0):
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
        self._days: dict[int, _Stats] = {}
        self._next_s: int | None = None
        self._n_seen = 0
        self._guard_commands = 0

    @classmethod
    def for_run(cls, run: RunData, *, tolerances_k: Iterable[float] = DEFAULT_TOLERANCES_K,
                warmup_days: int | None = None) -> "KpiAccumulator":
        """An accumulator matching ``run``'s rooms, bounds and tick (warm-up from its metadata
        unless given)."""
        wd = warmup_days_of(run) if warmup_days is None else warmup_days
        return cls(run.tick_s, run.room_ids, run.pmv_low, run.pmv_high, tolerances_k=tolerances_k, warmup_days=wd)

    @property
    def ticks_per_day(self) -> int:
        return 86400 // self.tick_s

    def update(self, part: RunData) -> "KpiAccumulator":
        """Add the ticks of ``part`` (the next consecutive slice of the run). Returns self."""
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
        self._next_s = int(ts[-1]) + self.tick_s
        self._n_seen += n
        self._guard_commands += wallclock_guard_commands(part.controller_status, int(ts[0]) // self.tick_s,
                                                         int(ts[-1]) // self.tick_s)
        day = ts // 86400 - self.warmup_days
        pmv = pmv_series(part.t_oc_c, part.fan_speed_m_s)
        d, occ = _checked_discomfort(pmv, part.occupied, self.pmv_low, self.pmv_high)
        d = np.nan_to_num(d, nan=0.0)
        for di in np.unique(day):
            if di < 0:
                continue  # warm-up
            m = day == di
            s = _Stats(len(self.room_ids), len(self.tolerances_k))
            s.n_ticks = int(m.sum())
            s.power = _sum_checked(part.power_kw[m], "power_kw", part.run_id)
            s.heating = _sum_checked(part.heating_kw[m], "heating_kw", part.run_id)
            s.cooling = _sum_checked(part.cooling_kw[m], "cooling_kw", part.run_id)
            s.fan = _sum_checked(part.fan_kw[m], "fan_kw", part.run_id)
            s.spot = _sum_checked(part.spot_heater_kw[m], "spot_heater_kw", part.run_id)
            o = occ[m]
            dd = np.where(o, d[m], 0.0)
            s.occ = o.sum(axis=0).astype(np.int64)
            for j, tol in enumerate(self.tolerances_k):
                s.miss[j] = (o & (dd > P1 * tol)).sum(axis=0)
            s.miss_k_ticks = dd.sum(axis=0) / P1
            s.max_miss_k = float(dd[o].max() / P1) if o.any() else float("nan")
            self._days.setdefault(int(di), _Stats(len(self.room_ids), len(self.tolerances_k))).add(s)
        return self

    # -- results ---------------------------------------------------------------------------
    def _total(self) -> _Stats:
        tot = _Stats(len(self.room_ids), len(self.tolerances_k))
        for di in sorted(self._days):
            tot.add(self._days[di])
        return tot

    def _pct(self, miss: np.ndarray, occ: np.ndarray) -> float:
        n = int(occ.sum())
        return 100.0 * float(miss.sum()) / n if n else float("nan")

    def _stats_kpis(self, s: _Stats) -> dict[str, float]:
        h = self.tick_s / 3600.0
        out: dict[str, float] = {
            "ener_tot_kwh": s.power * h,
            "ener_heat_kwh": s.heating * h,
            "ener_cool_kwh": s.cooling * h,
            "ener_fan_kwh": s.fan * h,
            "ener_spot_kwh": s.spot * h,
            "n_days": s.n_ticks * self.tick_s / 86400.0,
        }
        out["ener_per_day_kwh"] = out["ener_tot_kwh"] / out["n_days"] if s.n_ticks else float("nan")
        for j, suf in enumerate(self._suffixes):
            out[f"disc_pct_pooled{suf}"] = self._pct(s.miss[j], s.occ)
        for r, room in enumerate(self.room_ids):
            for j, suf in enumerate(self._suffixes):
                out[f"disc_pct_{room}{suf}"] = self._pct(s.miss[j, r:r + 1], s.occ[r:r + 1])
        out["occ_samples_pooled"] = float(s.occ.sum())
        for r, room in enumerate(self.room_ids):
            out[f"occ_samples_{room}"] = float(s.occ[r])
        per_room_kh = s.miss_k_ticks * h
        out["tdis_kh"] = float(per_room_kh.mean()) if per_room_kh.size else float("nan")
        for r, room in enumerate(self.room_ids):
            out[f"tdis_{room}_kh"] = float(per_room_kh[r])
        out["disc_max_k"] = s.max_miss_k
        return out

    def result(self) -> dict[str, float]:
        """The KPI dict (docs/kpis.md) of the ticks seen so far."""
        out = self._stats_kpis(self._total())
        out["ctrl_wallclock_guard_n"] = float(self._guard_commands)   # warm-up included: flags the whole run
        if len(self._days) > 1:
            for di in sorted(self._days):
                day = self._stats_kpis(self._days[di])
                out[f"day{di}_ener_tot_kwh"] = day["ener_tot_kwh"]
                for suf in self._suffixes:
                    out[f"day{di}_disc_pct_pooled{suf}"] = day[f"disc_pct_pooled{suf}"]
                out[f"day{di}_tdis_kh"] = day["tdis_kh"]
        return out

    def notes(self) -> dict[str, str]:
        """Reasons for NaN KPIs and remarks (partial days, warm-up skipped)."""
        res = self.result()
        notes: dict[str, str] = {}
        for k, v in res.items():
            if isinstance(v, float) and math.isnan(v):
                if k == "ener_per_day_kwh":
                    notes[k] = "empty window"
                else:
                    notes[k] = "no occupied sample"
        for di, s in sorted(self._days.items()):
            if s.n_ticks < self.ticks_per_day:
                notes[f"day{di}"] = f"partial day: {s.n_ticks} of {self.ticks_per_day} ticks"
        if self.warmup_days:
            notes["warmup"] = f"the first {self.warmup_days} day(s) are warm-up and not evaluated"
        if self._n_seen == 0:
            notes["window"] = "no ticks"
        return notes


def _sum_checked(values: np.ndarray, name: str, run_id: str) -> float:
    v = np.asarray(values, dtype=float)
    if np.isnan(v).any():
        raise ValueError(f"run {run_id}: {name} has NaN values; energy is undefined")
    return float(v.sum())


def compute_kpis(run: RunData, *, warmup_days: int | None = None,
                 tolerances_k: Iterable[float] = DEFAULT_TOLERANCES_K) -> dict[str, float]:
    """All run KPIs of docs/kpis.md in one pass, keyed by stable short names.

    Parameters
    ----------
    run : the run's arrays
    warmup_days : days at the start not evaluated; default from the run's metadata
        (:func:`warmup_days_of`)
    tolerances_k : discomfort tolerances [K] (default 0 and 0.01 K)

    Returns
    -------
    dict of floats: ``ener_tot_kwh``, ``disc_pct_pooled``, ``disc_pct_pooled_tol001``,
    ``disc_pct_<room>``, ``tdis_kh``, ... (per-day ``day<d>_...`` when the window spans several
    days). NaN where undefined; :meth:`KpiAccumulator.notes` gives the reasons.
    """
    return KpiAccumulator.for_run(run, tolerances_k=tolerances_k, warmup_days=warmup_days).update(run).result()


def kpi_unit(key: str) -> str:
    """Unit of a KPI key (docs/kpis.md)."""
    base = re.sub(r"^day\d+_", "", key)
    if base == "ener_per_day_kwh":
        return "kWh/day"
    if base.startswith("ener_") or base.endswith("_kwh") and not base.startswith("tdis"):
        return "kWh"
    if base.startswith("disc_pct") or base.endswith("_pct"):
        return "%"
    if base == "tdis_kh":
        return "K h/room"
    if base.startswith("tdis_") and base.endswith("_kh"):
        return "K h"
    if base == "disc_max_k":
        return "K"
    if base.startswith("occ_samples") or base.endswith("_samples"):
        return "samples"
    if base == "n_days":
        return "day"
    if base == "ctrl_wallclock_guard_n":
        return "commands"
    return ""
