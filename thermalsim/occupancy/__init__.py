"""Occupancy strings, real data loaders, the stochastic generator and error injection.

Paper §4.2 (Jain et al., Energy Informatics 1:60, 2018); see ``docs/occupancy.md`` for the
data, the resampling and gap rules, the generator's calibration, the error matrix, the
injection procedure and its tolerance; ``thermalsim.occupancy.setup`` builds a scenario's pool.
"""

from thermalsim.occupancy.datasets import OccupancyDataError, load_arup, load_generic_csv, load_uci
from thermalsim.occupancy.error_matrix import cached_hamming_matrix, hamming_matrix
from thermalsim.occupancy.generator import PageModel, compare_statistics, fit_page_model
from thermalsim.occupancy.injection import (
    DEFAULT_TOLERANCE_PCT,
    Injection,
    NoCandidateError,
    candidates,
    inject,
    patterns,
    reference_index,
)
from thermalsim.occupancy.injector import Assignment, OccupancyInjector, build_assignment, eligible_actuals
from thermalsim.occupancy.pool import (
    DEFAULT_HOLD_TIME_S,
    OccupancyPool,
    build_default_pool,
    generate_like,
    grow_pool,
    select_days,
)
from thermalsim.occupancy.strings import (
    FORECAST_STEP_S,
    SAMPLES_PER_DAY,
    TICK_S,
    OccupancyDay,
    change_quantum_slots,
    fill_short_absences,
    forecast_10min,
    from_string,
    to_string,
)

__all__ = [
    "TICK_S", "SAMPLES_PER_DAY", "FORECAST_STEP_S", "OccupancyDay", "forecast_10min",
    "to_string", "from_string", "fill_short_absences", "change_quantum_slots",
    "OccupancyDataError", "load_uci", "load_arup", "load_generic_csv",
    "OccupancyPool", "select_days", "build_default_pool", "grow_pool", "generate_like", "DEFAULT_HOLD_TIME_S",
    "PageModel", "fit_page_model", "compare_statistics",
    "hamming_matrix", "cached_hamming_matrix",
    "DEFAULT_TOLERANCE_PCT", "Injection", "NoCandidateError", "reference_index", "candidates",
    "inject", "patterns",
    "OccupancyInjector", "Assignment", "build_assignment", "eligible_actuals",
]
