"""KPIs of ThermalSim runs (paper Eqs. 10-14; specification in docs/kpis.md): pure functions on
arrays, the KPI declarations (registry), the incremental KpiAccumulator, compute_kpis(run), the
ISO 7730 PMV, and StreamingKpis (KPIs of a run while its messages stream)."""
from thermalsim.metrics.kpis import (
    DEFAULT_ROOM_LIMITS_C, DEFAULT_TOLERANCES_K, ComfortSeries, KpiAccumulator, comfort_series, compute_kpis,
    daily_energy_kwh, discomfort_degree_hours, discomfort_pct, discomfort_series, energy_kwh, iso_discomfort_kpis,
    kpi_unit, pmv_series, robustness_pct, robustness_summary, room_limits_of, slice_run, spread_std,
    tolerance_suffix, warmup_days_of, within_limits,
)
from thermalsim.metrics.registry import RUN_KPIS, KpiSpec, kpi_spec

__all__ = [
    "DEFAULT_ROOM_LIMITS_C", "DEFAULT_TOLERANCES_K", "ComfortSeries", "KpiAccumulator", "comfort_series",
    "compute_kpis", "daily_energy_kwh", "discomfort_degree_hours", "discomfort_pct", "discomfort_series", "energy_kwh",
    "iso_discomfort_kpis", "kpi_unit", "pmv_series", "robustness_pct", "robustness_summary", "room_limits_of",
    "slice_run", "spread_std", "tolerance_suffix", "warmup_days_of", "within_limits", "RUN_KPIS", "KpiSpec",
    "kpi_spec",
]
