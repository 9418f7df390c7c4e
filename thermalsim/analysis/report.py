"""The analyser's report of one run: kpis.json, the time-series table and the overview plot.

Every file is written crash-safe (thermalsim.outputs: temporary name, renamed when complete;
``OutputError`` names the path), and ``kpis.json`` - the "done" marker campaigns look for -
is written last, so a report interrupted part-way never looks complete.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

from thermalsim.analysis.timeseries import write_timeseries
from thermalsim.metrics.iso import IsoAssumptions, iso_assumptions
from thermalsim.metrics.kpis import ComfortSeries, KpiAccumulator, comfort_series, room_limits_of, warmup_days_of
from thermalsim.outputs import ensure_dir, output_error, write_text
from thermalsim.recording.rundata import RunData

__all__ = ["report", "run_kpis", "kpis_document", "write_kpis_json", "KPIS_JSON_VERSION"]

#: Version of the kpis.json layout (docs/kpis.md §5).
KPIS_JSON_VERSION = 1


def kpis_document(acc: KpiAccumulator, run_id: str, complete: bool, *,
                  extra_notes: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The kpis.json document of an accumulator (docs/kpis.md §5): KPIs (NaN as null), their
    units from the declarations, the notes and the assumptions."""
    kpis = acc.result()
    notes = acc.notes()
    if extra_notes:
        notes.update(extra_notes)
    if not complete:
        notes["complete"] = "the recording ended before the run's last tick; KPIs cover the recorded ticks only"
    assumptions: dict[str, Any] = {
        "warmup_days": acc.warmup_days,
        "tolerances_k": list(acc.tolerances_k),
        "room_limits_c": list(acc.room_limits_c),
        "linear_bounds_pmv": {room: [float(lo), float(hi)] for room, lo, hi in
                              zip(acc.room_ids, acc.pmv_low, acc.pmv_high)},
    }
    if acc.iso is not None and acc.iso_bounds is not None:
        assumptions["iso_pmv"] = acc.iso.describe()
        assumptions["iso_bounds_pmv"] = {room: [float(lo), float(hi)] for room, lo, hi in
                                         zip(acc.room_ids, *acc.iso_bounds)}
    return {
        "version": KPIS_JSON_VERSION,
        "run_id": run_id,
        "complete": bool(complete),
        "kpis": {k: _json_value(v) for k, v in kpis.items()},
        "units": acc.units(),
        "notes": notes,
        "assumptions": assumptions,
    }


def write_kpis_json(path: str | Path, doc: Mapping[str, Any]) -> Path:
    """Write a kpis.json document crash-safe (NaN must already be null)."""
    return write_text(path, json.dumps(doc, indent=2, allow_nan=False) + "\n")


def _iso_for(run: RunData, met: float, clo: float | None, rh_pct: float, tr_c: float | None) -> IsoAssumptions:
    try:
        return iso_assumptions(run.season, met=met, clo=clo, rh_pct=rh_pct, tr_c=tr_c)
    except ValueError as exc:
        raise ValueError(f"run {run.run_id}: {exc}") from None


def pacing_kpis(run: RunData) -> tuple[dict[str, float], dict[str, str], dict[str, str]]:
    """Wall-clock pacing figures of a run against a building (docs/kpis.md, docs/bms.md §4), from
    the coordinator's last ``clock/pacing`` report: (kpis, units, notes); empty on logical time."""
    if run.pacing is None:
        return {}, {}, {}
    p = run.pacing
    kpis = {"pace_speed": float(p["speed"]), "pace_late_ticks_n": float(p["late_ticks"]),
            "pace_max_late_s": float(p["max_late_s"])}
    units = {"pace_speed": "-", "pace_late_ticks_n": "ticks", "pace_max_late_s": "s"}
    notes = {"pace_late_ticks_n": "ticks completed more than one tick period after their end on the wall clock "
                                  "(machine-dependent)"}
    topics = [topic for _, topic, _ in run.errors]
    if any(t.startswith("bms/") for t in topics) or "bms" in str(run.metadata.get("services", "")):
        kpis["bms_late_writes_n"] = float(topics.count("bms/late-write"))
        kpis["bms_behind_ticks_n"] = float(topics.count("bms/clock"))
        units.update(bms_late_writes_n="ticks", bms_behind_ticks_n="ticks")
        notes.update(bms_late_writes_n="ticks whose set points reached the building after the tick's end on the wall "
                                       "clock (they may act a tick late; machine-dependent)",
                     bms_behind_ticks_n="ticks read from a building already past them (the run fell behind it; "
                                        "machine-dependent)")
    return kpis, units, notes


def _with_pacing(doc: dict[str, Any], run: RunData) -> dict[str, Any]:
    kpis, units, notes = pacing_kpis(run)
    doc["kpis"].update(kpis)
    doc["units"].update(units)
    doc["notes"].update(notes)
    return doc


def run_kpis(run: RunData, *, warmup_days: int | None = None, iso_met: float = 1.1, iso_clo: float | None = None,
             iso_rh_pct: float = 50.0, iso_tr_c: float | None = None
             ) -> tuple[dict[str, float], dict[str, str], dict[str, Any], ComfortSeries]:
    """All KPIs of a run (linear, docs/kpis.md §2-3.4, plus ISO §3.5), their notes, the
    assumptions, and the comfort series (PMV, ISO PMV) they were computed from.
    Returns (kpis, notes, assumptions, comfort)."""
    wd = warmup_days_of(run) if warmup_days is None else int(warmup_days)
    iso = _iso_for(run, iso_met, iso_clo, iso_rh_pct, iso_tr_c)
    comfort = comfort_series(run, iso)
    acc = KpiAccumulator.for_run(run, warmup_days=wd, iso=iso, room_limits_c=room_limits_of(run))
    acc.update(run, comfort)
    doc = _with_pacing(kpis_document(acc, run.run_id, run.complete), run)
    kpis = acc.result()
    kpis.update(pacing_kpis(run)[0])
    return kpis, doc["notes"], doc["assumptions"], comfort


def _json_value(v: float) -> float | None:
    return None if isinstance(v, float) and (math.isnan(v) or math.isinf(v)) else v


def report(run: RunData, out_dir: str | Path, *, timeseries_format: str = "csv",
           warmup_days: int | None = None, plot: bool = True, timeseries: bool = True) -> dict[str, float]:
    """Write ``timeseries.csv`` (or ``.parquet``), ``plot.png`` and, last, ``kpis.json`` into ``out_dir``.

    kpis.json (docs/kpis.md §5): ``{"version", "run_id", "complete", "kpis", "units", "notes",
    "assumptions"}``, NaN written as null with a note. The PMV is computed once and shared by
    the KPIs, the table and the plot. Returns the KPI dict (NaN kept as NaN).
    """
    if timeseries_format not in ("csv", "parquet"):
        raise ValueError(f"timeseries_format must be 'csv' or 'parquet', got {timeseries_format!r}")
    out = ensure_dir(out_dir)
    # an earlier report's done marker goes first: until the new one is written whole, the folder
    # must not look like a complete report of this recording
    try:
        (out / "kpis.json").unlink(missing_ok=True)
    except OSError as exc:
        raise output_error(out / "kpis.json", exc) from None
    wd = warmup_days_of(run) if warmup_days is None else int(warmup_days)
    iso = _iso_for(run, 1.1, None, 50.0, None)
    comfort = comfort_series(run, iso)
    acc = KpiAccumulator.for_run(run, warmup_days=wd, iso=iso, room_limits_c=room_limits_of(run)).update(run, comfort)
    kpis = acc.result()
    kpis.update(pacing_kpis(run)[0])
    if timeseries:
        write_timeseries(run, out / f"timeseries.{timeseries_format}", comfort=comfort)
    if plot:
        from thermalsim.analysis.plot import plot_run    # matplotlib only when a plot is drawn

        plot_run(run, out / "plot.png", kpis=kpis, comfort=comfort)
    write_kpis_json(out / "kpis.json", _with_pacing(kpis_document(acc, run.run_id, run.complete), run))
    return kpis
