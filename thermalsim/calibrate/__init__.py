"""Calibration of the plant's thermal model to measured room data (project issue 5).

Fits the grey-box parameters of the single-region model (Eq. 1 in [1]: C, alpha_ex, the
heating/cooling coefficient, the load Q, optionally a solar aperture) by free-run
simulation error with the plant's own step function, estimates their uncertainty
(Jacobian SE, day bootstrap), checks which two-region parameters the data can identify,
and validates by leave-p-out cross-validation over days as the paper does (§4, p = 5).
See docs/calibration.md.

Pure core (no I/O): :mod:`model`, :mod:`fit`, :mod:`crossval`. Edges: :mod:`mapping`,
:mod:`data` (CSV in), :mod:`report` (TOML, CSV, PNG, Markdown out), :mod:`cli`.

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018).
"""
from thermalsim.calibrate.crossval import CrossValidationResult, FoldResult, cross_validate, select_folds
from thermalsim.calibrate.data import CalibrationData, load_series
from thermalsim.calibrate.errors import CalibrationDataError
from thermalsim.calibrate.fit import (
    BootstrapResult, DerivedQuantity, FitResult, ParameterEstimate, bootstrap, fit, residuals, with_bootstrap,
)
from thermalsim.calibrate.mapping import (
    CsvMapping, HeatingMapping, SeriesColumn, example_mapping, load_mapping, mapping_from_dict,
)
from thermalsim.calibrate.model import (
    ModelSpec, ParamSpec, day_rmse, one_step_ahead, persistence, plant_params, pooled_rmse, simulate, simulate_plant,
)
from thermalsim.calibrate.pipeline import CalibrationOptions, CalibrationOutcome, run_calibration
from thermalsim.calibrate.report import building_toml_text, write_building_toml, write_report

__all__ = [
    "CalibrationData", "CalibrationDataError", "CalibrationOptions", "CalibrationOutcome", "CrossValidationResult",
    "CsvMapping", "BootstrapResult", "DerivedQuantity", "FitResult", "FoldResult", "HeatingMapping", "ModelSpec",
    "ParamSpec", "ParameterEstimate", "SeriesColumn", "bootstrap", "building_toml_text", "cross_validate", "day_rmse",
    "example_mapping", "fit", "load_mapping", "load_series", "mapping_from_dict", "one_step_ahead", "persistence",
    "plant_params", "pooled_rmse", "residuals", "run_calibration", "select_folds", "simulate", "simulate_plant",
    "with_bootstrap", "write_building_toml", "write_report",
]
