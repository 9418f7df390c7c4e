"""KPIs of ThermalSim runs (paper Eqs. 10-14; specification in docs/kpis.md): pure functions on
arrays, the incremental KpiAccumulator and compute_kpis(run)."""
from thermalsim.metrics.kpis import (
    DEFAULT_TOLERANCES_K, KpiAccumulator, compute_kpis, daily_energy_kwh, discomfort_degree_hours,
    discomfort_pct, discomfort_series, energy_kwh, kpi_unit, pmv_series, robustness_pct, robustness_summary,
    slice_run, spread_std, tolerance_suffix, warmup_days_of, within_limits,
)

__all__ = [
    "DEFAULT_TOLERANCES_K", "KpiAccumulator", "compute_kpis", "daily_energy_kwh", "discomfort_degree_hours",
    "discomfort_pct", "discomfort_series", "energy_kwh", "kpi_unit", "pmv_series", "robustness_pct",
    "robustness_summary", "slice_run", "spread_std", "tolerance_suffix", "warmup_days_of", "within_limits",
]
