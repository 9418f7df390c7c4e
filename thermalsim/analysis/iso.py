"""ISO 7730 / ASHRAE 55 PMV next to the linear PMV: implemented in :mod:`thermalsim.metrics.iso`
(the KPIs use it); re-exported here for the analyser's callers."""
from thermalsim.metrics.iso import (
    CATEGORY_B_PMV, ISO_LIMITS, SEASON_CLO, IsoAssumptions, IsoPmvResult, iso_assumptions, iso_band_bounds,
    iso_pmv_of, iso_pmv_series,
)
from thermalsim.metrics.kpis import iso_discomfort_kpis

__all__ = ["CATEGORY_B_PMV", "ISO_LIMITS", "SEASON_CLO", "IsoAssumptions", "IsoPmvResult", "iso_assumptions",
           "iso_band_bounds", "iso_pmv_of", "iso_pmv_series", "iso_discomfort_kpis"]
