"""ISO 7730 / ASHRAE 55 (Fanger) PMV of a run, via pythermalcomfort, next to the linear PMV (Eq. 11).

The plant model knows only air temperatures and the SPOT fan speed, so the other PMV inputs are
assumptions, stated in :class:`IsoAssumptions` and written into kpis.json (docs/kpis.md §3.5):

* air temperature t_db = T_oc (occupied region), mean radiant temperature t_r = T_oc unless a
  fixed value is given (no surface temperatures in the model);
* air speed v = max(v_fan, 0.1 m/s) (0.1 m/s = still air), relative air speed
  v_r = v_relative(v, met) = v + 0.3 (met - 1) (pythermalcomfort, ISO 7730 / ASHRAE 55);
* relative humidity 50 %; met 1.1 (seated typing, ASHRAE 55 Table 5.2.1.2);
* clothing: summer 0.5 clo, winter 1.0 clo (ASHRAE 55's typical summer / winter ensembles).

pythermalcomfort returns NaN outside the ISO 7730 applicability limits (10 <= t_db <= 30 degC,
10 <= t_r <= 40 degC, 0 <= v_r <= 1 m/s, -2 <= PMV <= 2, ...). Those samples are counted, with the
reason, and reported; they are never silently dropped.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np
from pythermalcomfort.environment import v_relative
from pythermalcomfort.models import pmv_ppd_iso

from thermalsim.recording.rundata import RunData

__all__ = ["IsoAssumptions", "IsoPmvResult", "iso_pmv_series", "iso_pmv_of", "SEASON_CLO", "CATEGORY_B_PMV"]

#: Clothing insulation assumed per season [clo] (ASHRAE 55 typical summer / winter clothing).
SEASON_CLO: dict[str, float] = {"summer": 0.5, "winter": 1.0}
#: ISO 7730 applicability limits as pythermalcomfort applies them (inclusive).
ISO_LIMITS: dict[str, tuple[float, float]] = {
    "t_db": (10.0, 30.0), "t_r": (10.0, 40.0), "v_r": (0.0, 1.0), "pmv": (-2.0, 2.0),
}
#: ISO 7730 category B comfort range |PMV| <= 0.5.
CATEGORY_B_PMV = 0.5


@dataclass(frozen=True)
class IsoAssumptions:
    """Inputs of the ISO PMV that the simulation does not provide."""

    met: float = 1.1                 # [met]
    clo: float = 0.5                 # [clo]
    rh_pct: float = 50.0             # relative humidity [%]
    tr_c: float | None = None        # mean radiant temperature [degC]; None: equal to T_oc
    still_air_m_s: float = 0.1       # air speed without fan [m/s]
    model: str = "7730-2025"         # ISO 7730 edition passed to pythermalcomfort

    def describe(self) -> dict[str, object]:
        d: dict[str, object] = asdict(self)
        d["tr"] = "T_oc (mean radiant = occupied-region air temperature)" if self.tr_c is None else f"{self.tr_c} degC"
        d["t_db"] = "T_oc (occupied-region air temperature)"
        d["v_r"] = f"v_relative(max(v_fan, {self.still_air_m_s}), met) = v + 0.3 (met - 1)"
        d["bounds"] = "ISO PMV of the still-air comfort band edges (T_low, T_high at still air)"
        d["library"] = "pythermalcomfort.models.pmv_ppd_iso(limit_inputs=True, round_output=False)"
        return d


@dataclass(frozen=True)
class IsoPmvResult:
    """ISO PMV of every (tick, room) sample and the comfort band's ISO bounds.

    pmv : (n_ticks, n_rooms) ISO 7730 PMV [-], NaN where the library's limits exclude it
    pmv_low, pmv_high : (n_rooms,) ISO PMV of the band edges in still air [-]
    invalid : (n_ticks, n_rooms) bool, True where pmv is NaN
    reasons : limit name ("t_db", "t_r", "v_r", "pmv", "other") -> (n_ticks, n_rooms) bool mask
    assumptions : the inputs used
    """

    pmv: np.ndarray
    pmv_low: np.ndarray
    pmv_high: np.ndarray
    invalid: np.ndarray
    reasons: dict[str, np.ndarray]
    assumptions: IsoAssumptions


def _iso(tdb: np.ndarray, tr: np.ndarray, v: np.ndarray, a: IsoAssumptions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(limited pmv, unlimited pmv, v_r) for flat arrays; the library's range warnings are
    captured here because the caller counts and reports every NaN itself."""
    vr = np.asarray(v_relative(v, a.met), dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        lim = pmv_ppd_iso(tdb=tdb, tr=tr, vr=vr, rh=a.rh_pct, met=a.met, clo=a.clo, model=a.model,
                          limit_inputs=True, round_output=False).pmv
        raw = pmv_ppd_iso(tdb=tdb, tr=tr, vr=vr, rh=a.rh_pct, met=a.met, clo=a.clo, model=a.model,
                          limit_inputs=False, round_output=False).pmv
    return np.asarray(lim, dtype=float), np.asarray(raw, dtype=float), vr


def iso_assumptions(season: str, *, met: float = 1.1, clo: float | None = None, rh_pct: float = 50.0,
                    tr_c: float | None = None, still_air_m_s: float = 0.1) -> IsoAssumptions:
    """The ISO inputs for a season: clo defaults to SEASON_CLO[season] (summer 0.5, winter 1.0) [clo]."""
    if clo is None:
        if season not in SEASON_CLO:
            raise ValueError(f"season {season!r} has no default clo; pass clo=")
        clo = SEASON_CLO[season]
    return IsoAssumptions(met=float(met), clo=float(clo), rh_pct=float(rh_pct), tr_c=tr_c,
                          still_air_m_s=float(still_air_m_s))


def iso_pmv_of(t_oc_c: np.ndarray, fan_speed_m_s: np.ndarray, t_low_c: np.ndarray, t_high_c: np.ndarray,
               a: IsoAssumptions, *, bounds: tuple[np.ndarray, np.ndarray] | None = None) -> IsoPmvResult:
    """ISO 7730 PMV of each (tick, room) sample and the band's ISO bounds (pure; arrays in, arrays out).

    Parameters
    ----------
    t_oc_c : (n_ticks, n_rooms) occupied-region temperature [degC]
    fan_speed_m_s : (n_ticks, n_rooms) SPOT fan air speed [m/s]
    t_low_c, t_high_c : (n_rooms,) still-air comfort band [degC]
    a : the assumed inputs (met, clo, humidity, radiant temperature, still air)
    bounds : the band's ISO bounds when already known (:func:`iso_band_bounds` of the same band)
    """
    t = np.asarray(t_oc_c, dtype=float)
    shape = t.shape
    v = np.maximum(np.asarray(fan_speed_m_s, dtype=float), a.still_air_m_s)
    tr = t if a.tr_c is None else np.full(shape, float(a.tr_c))
    lim, raw, vr = _iso(t.ravel(), tr.ravel(), v.ravel(), a)
    invalid = np.isnan(lim)
    reasons = {
        "t_db": ~((t.ravel() >= ISO_LIMITS["t_db"][0]) & (t.ravel() <= ISO_LIMITS["t_db"][1])),
        "t_r": ~((tr.ravel() >= ISO_LIMITS["t_r"][0]) & (tr.ravel() <= ISO_LIMITS["t_r"][1])),
        "v_r": ~((vr >= ISO_LIMITS["v_r"][0]) & (vr <= ISO_LIMITS["v_r"][1])),
        "pmv": ~((raw >= ISO_LIMITS["pmv"][0]) & (raw <= ISO_LIMITS["pmv"][1])),
    }
    reasons = {k: m & invalid for k, m in reasons.items()}
    explained = np.zeros_like(invalid)
    for m in reasons.values():
        explained |= m
    reasons["other"] = invalid & ~explained

    n_rooms = shape[1] if len(shape) == 2 else 1
    t_low = np.broadcast_to(np.asarray(t_low_c, dtype=float), (n_rooms,))
    t_high = np.broadcast_to(np.asarray(t_high_c, dtype=float), (n_rooms,))
    b_low, b_high = bounds if bounds is not None else iso_band_bounds(t_low, t_high, a)
    return IsoPmvResult(
        pmv=lim.reshape(shape), pmv_low=b_low, pmv_high=b_high,
        invalid=invalid.reshape(shape), reasons={k: m.reshape(shape) for k, m in reasons.items()}, assumptions=a,
    )


def iso_band_bounds(t_low_c: np.ndarray, t_high_c: np.ndarray, a: IsoAssumptions) -> tuple[np.ndarray, np.ndarray]:
    """ISO PMV of the still-air band edges (T_low, T_high at ``a.still_air_m_s``), per room [-]."""
    t_low = np.asarray(t_low_c, dtype=float).ravel()
    t_high = np.asarray(t_high_c, dtype=float).ravel()
    n = t_low.size
    edges = np.concatenate([t_low, t_high])
    tr_edges = edges if a.tr_c is None else np.full(edges.shape, float(a.tr_c))
    b_lim, _, _ = _iso(edges, tr_edges, np.full(edges.shape, a.still_air_m_s), a)
    if np.isnan(b_lim).any():
        raise ValueError(f"the comfort band {list(edges)} degC has no ISO PMV under {a}")
    return b_lim[:n].copy(), b_lim[n:].copy()


def iso_pmv_series(run: RunData, *, met: float = 1.1, clo: float | None = None, rh_pct: float = 50.0,
                   tr_c: float | None = None, still_air_m_s: float = 0.1) -> IsoPmvResult:
    """ISO 7730 PMV of each (tick, room) of a run, with the band's ISO bounds.

    Parameters
    ----------
    run : the run's arrays (t_oc_c, fan_speed_m_s, t_low_c, t_high_c, season)
    met : metabolic rate [met] (1.1: seated typing)
    clo : clothing insulation [clo]; default by season (SEASON_CLO: summer 0.5, winter 1.0)
    rh_pct : relative humidity [%]
    tr_c : mean radiant temperature [degC]; None: equal to T_oc
    still_air_m_s : air speed without fan [m/s]; the fan's speed counts when higher

    Returns
    -------
    IsoPmvResult (NaN samples flagged with their reasons)
    """
    try:
        a = iso_assumptions(run.season, met=met, clo=clo, rh_pct=rh_pct, tr_c=tr_c, still_air_m_s=still_air_m_s)
        return iso_pmv_of(run.t_oc_c, run.fan_speed_m_s, run.t_low_c, run.t_high_c, a)
    except ValueError as exc:
        raise ValueError(f"run {run.run_id}: {exc}") from None
