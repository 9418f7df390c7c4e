"""The analyser: a run's time series (CSV/Parquet), overview plot, ISO 7730 PMV next to the
linear PMV, and the report (kpis.json + timeseries + plot.png). Works on RunData only.

``plot_run`` is imported on first use: matplotlib costs a campaign worker, which only
writes kpis.json, about half a second of imports."""
from typing import Any

from thermalsim.analysis.iso import (
    IsoAssumptions, IsoPmvResult, SEASON_CLO, iso_assumptions, iso_discomfort_kpis, iso_pmv_series,
)
from thermalsim.analysis.report import KPIS_JSON_VERSION, kpis_document, report, run_kpis, write_kpis_json
from thermalsim.analysis.timeseries import tick_times, timeseries_frame, write_timeseries

__all__ = [
    "IsoAssumptions", "IsoPmvResult", "SEASON_CLO", "iso_assumptions", "iso_discomfort_kpis", "iso_pmv_series",
    "plot_run", "KPIS_JSON_VERSION", "kpis_document", "report", "run_kpis", "write_kpis_json", "tick_times",
    "timeseries_frame", "write_timeseries",
]


def __getattr__(name: str) -> Any:
    if name == "plot_run":
        from thermalsim.analysis.plot import plot_run
        return plot_run
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
