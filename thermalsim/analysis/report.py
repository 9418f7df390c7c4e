"""The analyser's report of one run: kpis.json, the time-series table and the overview plot."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from thermalsim.analysis.iso import iso_discomfort_kpis, iso_pmv_series
from thermalsim.analysis.plot import plot_run
from thermalsim.analysis.timeseries import write_timeseries
from thermalsim.metrics.kpis import DEFAULT_TOLERANCES_K, KpiAccumulator, kpi_unit, warmup_days_of
from thermalsim.recording.rundata import RunData

__all__ = ["report", "run_kpis", "KPIS_JSON_VERSION"]

#: Version of the kpis.json layout (docs/kpis.md §5).
KPIS_JSON_VERSION = 1


def run_kpis(run: RunData, *, warmup_days: int | None = None, iso_met: float = 1.1, iso_clo: float | None = None,
             iso_rh_pct: float = 50.0, iso_tr_c: float | None = None) -> tuple[dict[str, float], dict[str, str],
                                                                                dict[str, Any], Any]:
    """All KPIs of a run (linear, docs/kpis.md §2-3.4, plus ISO §3.5), their notes, the
    assumptions, and the ISO PMV result. Returns (kpis, notes, assumptions, iso)."""
    wd = warmup_days_of(run) if warmup_days is None else int(warmup_days)
    acc = KpiAccumulator.for_run(run, warmup_days=wd).update(run)
    kpis = acc.result()
    notes = acc.notes()
    iso = iso_pmv_series(run, met=iso_met, clo=iso_clo, rh_pct=iso_rh_pct, tr_c=iso_tr_c)
    iso_kpis, iso_notes = iso_discomfort_kpis(run, iso, warmup_days=wd)
    kpis.update(iso_kpis)
    notes.update(iso_notes)
    if run.pacing is not None:          # wall-clock pacing (services/coordinator/pacing.py, docs/kpis.md)
        kpis["pace_speed"] = float(run.pacing["speed"])
        kpis["pace_late_ticks_n"] = float(run.pacing["late_ticks"])
        kpis["pace_max_late_s"] = float(run.pacing["max_late_s"])
        notes["pace_late_ticks_n"] = ("ticks completed more than one tick period after their end on the wall clock "
                                      "(machine-dependent)")
    if not run.complete:
        notes["complete"] = "the recording ended before the run's last tick; KPIs cover the recorded ticks only"
    assumptions: dict[str, Any] = {
        "warmup_days": wd,
        "tolerances_k": list(DEFAULT_TOLERANCES_K),
        "iso_pmv": iso.assumptions.describe(),
        "iso_bounds_pmv": {room: [float(lo), float(hi)] for room, lo, hi in
                           zip(run.room_ids, iso.pmv_low, iso.pmv_high)},
        "linear_bounds_pmv": {room: [float(lo), float(hi)] for room, lo, hi in
                              zip(run.room_ids, run.pmv_low, run.pmv_high)},
    }
    return kpis, notes, assumptions, iso


def _json_value(v: float) -> float | None:
    return None if isinstance(v, float) and (math.isnan(v) or math.isinf(v)) else v


def report(run: RunData, out_dir: str | Path, *, timeseries_format: str = "csv",
           warmup_days: int | None = None) -> dict[str, float]:
    """Write ``kpis.json``, ``timeseries.csv`` (or ``.parquet``) and ``plot.png`` into ``out_dir``.

    kpis.json (docs/kpis.md §5): ``{"version", "run_id", "complete", "kpis", "units", "notes",
    "assumptions"}``, NaN written as null with a note. Returns the KPI dict (NaN kept as NaN).
    """
    if timeseries_format not in ("csv", "parquet"):
        raise ValueError(f"timeseries_format must be 'csv' or 'parquet', got {timeseries_format!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kpis, notes, assumptions, iso = run_kpis(run, warmup_days=warmup_days)
    doc = {
        "version": KPIS_JSON_VERSION,
        "run_id": run.run_id,
        "complete": bool(run.complete),
        "kpis": {k: _json_value(v) for k, v in kpis.items()},
        "units": {k: kpi_unit(k) for k in kpis},
        "notes": notes,
        "assumptions": assumptions,
    }
    (out / "kpis.json").write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    write_timeseries(run, out / f"timeseries.{timeseries_format}", iso=iso)
    plot_run(run, out / "plot.png", kpis=kpis)
    return kpis
