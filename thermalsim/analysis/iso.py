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

from thermalsim.metrics.kpis import ROOM_ID_PATTERN, warmup_days_of
from thermalsim.recording.rundata import RunData

__all__ = ["IsoAssumptions", "IsoPmvResult", "iso_pmv_series", "iso_discomfort_kpis", "SEASON_CLO"]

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
    if clo is None:
        if run.season not in SEASON_CLO:
            raise ValueError(f"run {run.run_id}: season {run.season!r} has no default clo; pass clo=")
        clo = SEASON_CLO[run.season]
    a = IsoAssumptions(met=float(met), clo=float(clo), rh_pct=float(rh_pct), tr_c=tr_c,
                       still_air_m_s=float(still_air_m_s))
    t = np.asarray(run.t_oc_c, dtype=float)
    shape = t.shape
    v = np.maximum(np.asarray(run.fan_speed_m_s, dtype=float), a.still_air_m_s)
    tr = t if tr_c is None else np.full(shape, float(tr_c))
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

    n_rooms = len(run.room_ids)
    t_low = np.broadcast_to(np.asarray(run.t_low_c, dtype=float), (n_rooms,))
    t_high = np.broadcast_to(np.asarray(run.t_high_c, dtype=float), (n_rooms,))
    edges = np.concatenate([t_low, t_high])
    tr_edges = edges if tr_c is None else np.full(edges.shape, float(tr_c))
    b_lim, _, _ = _iso(edges, tr_edges, np.full(edges.shape, a.still_air_m_s), a)
    if np.isnan(b_lim).any():
        raise ValueError(f"run {run.run_id}: the comfort band {list(edges)} degC has no ISO PMV under {a}")
    return IsoPmvResult(
        pmv=lim.reshape(shape), pmv_low=b_lim[:n_rooms].copy(), pmv_high=b_lim[n_rooms:].copy(),
        invalid=invalid.reshape(shape), reasons={k: m.reshape(shape) for k, m in reasons.items()}, assumptions=a,
    )


def iso_discomfort_kpis(run: RunData, iso: IsoPmvResult, *,
                        warmup_days: int | None = None) -> tuple[dict[str, float], dict[str, str]]:
    """ISO-based discomfort KPIs (docs/kpis.md §3.5) and their notes.

    ``disc_pct_iso_pooled`` / ``disc_pct_iso_<room>``: Eq. 13 with the ISO PMV and the band's ISO
    bounds, over occupied samples with a valid ISO PMV; ``disc_pct_iso_catb_pooled``: share of
    those with |PMV| > 0.5 (ISO 7730 category B); ``iso_nan_occ_samples``: occupied samples
    excluded because the ISO PMV is NaN (reasons in the notes). Warm-up days are skipped as in
    :func:`thermalsim.metrics.compute_kpis`.
    """
    wd = warmup_days_of(run) if warmup_days is None else int(warmup_days)
    keep = np.asarray(run.sim_time_s) >= wd * 86400
    occ = np.asarray(run.occupied).astype(bool) & keep[:, None]
    valid = occ & ~iso.invalid
    p = np.where(valid, iso.pmv, 0.0)
    miss = valid & ((p < iso.pmv_low) | (p > iso.pmv_high))
    catb = valid & (np.abs(p) > CATEGORY_B_PMV)
    out: dict[str, float] = {}
    notes: dict[str, str] = {}

    def put(key: str, num: np.ndarray, den: np.ndarray, occupied: np.ndarray) -> None:
        n = int(den.sum())
        out[key] = 100.0 * float(num.sum()) / n if n else float("nan")
        if not n:
            notes[key] = ("no occupied sample" if not occupied.any()
                          else "every occupied sample is outside the ISO 7730 limits")

    put("disc_pct_iso_pooled", miss, valid, occ)
    put("disc_pct_iso_catb_pooled", catb, valid, occ)
    for r, room in enumerate(run.room_ids):
        if not ROOM_ID_PATTERN.match(room):
            raise ValueError(f"room id {room!r} cannot be used in KPI keys")
        put(f"disc_pct_iso_{room}", miss[:, r], valid[:, r], occ[:, r])
    n_nan = int((occ & iso.invalid).sum())
    out["iso_nan_occ_samples"] = float(n_nan)
    if n_nan:
        why = ", ".join(f"{name}: {int((m & occ).sum())}" for name, m in iso.reasons.items() if (m & occ).any())
        notes["iso_nan_occ_samples"] = (f"{n_nan} of {int(occ.sum())} occupied samples have no ISO PMV (outside the "
                                        f"ISO 7730 limits; samples per failed limit: {why}); they are excluded "
                                        "from the disc_pct_iso_* KPIs")
    return out, notes
