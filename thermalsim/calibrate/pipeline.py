"""The whole calibration in one call: read, fit, bootstrap, cross-validate, analyse, report."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from thermalsim.calibrate.crossval import CrossValidationResult, cross_validate
from thermalsim.calibrate.data import CalibrationData, load_series
from thermalsim.calibrate.fit import FitResult, bootstrap, fit, with_bootstrap
from thermalsim.calibrate.mapping import CsvMapping
from thermalsim.calibrate.model import DEFAULT_BOUNDS, ModelSpec
from thermalsim.calibrate.report import Alternative, ReportInputs, write_report

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CalibrationOptions:
    """Options of :func:`run_calibration` (defaults = the documented worked example).

    p, n_folds, exhaustive, seed : leave-p-out (see crossval); seed also seeds the bootstrap
    n_boot       : day-bootstrap refits (0 = none)
    plant_tau_s  : plant tick [s] the model is stepped at
    fixed        : parameters held fixed; None = the default anchor (ModelSpec.for_data)
    bounds       : box bounds (lower, upper) per parameter, over the mapping's [bounds] and the defaults
    two_region   : also fit the two-region model and report the identifiability of C_oc, alpha_in
    sensor       : two-region: which temperature the room sensor measures (t_un | t_oc)
    compare_solar: also cross-validate with the solar extension toggled (if a column is mapped)
    """

    p: int = 5
    n_folds: int = 30
    exhaustive: bool = False
    seed: int = 0
    n_boot: int = 50
    plant_tau_s: float = 30.0
    fixed: Mapping[str, float] | None = None
    two_region: bool = True
    sensor: str = "t_un"
    compare_solar: bool = True
    room_id: str = "room1"
    building_name: str | None = None
    progress: bool = False
    command: str = ""
    bounds: Mapping[str, tuple[float, float]] | None = None   # (lower, upper) overrides; CLI --bound


@dataclass(frozen=True)
class CalibrationOutcome:
    """What :func:`run_calibration` produced."""

    data: CalibrationData
    fit: FitResult
    cv: CrossValidationResult
    two_region: FitResult | None
    alternatives: tuple[Alternative, ...]
    files: dict[str, Path] = field(default_factory=dict)


def _bounds(mapping: CsvMapping, opt: CalibrationOptions) -> dict[str, tuple[float, float, float]]:
    """(lower, upper, initial) per overridden parameter: the mapping's [bounds], then the options'."""
    merged = {**dict(mapping.bounds), **dict(opt.bounds or {})}
    out = {}
    for name, (lo, hi) in merged.items():
        out[name] = (lo, hi, DEFAULT_BOUNDS[name][2])   # ModelSpec clips the initial value into [lo, hi]
        log.info("bounds of %s: [%g, %g] (default [%g, %g])", name, lo, hi, *DEFAULT_BOUNDS[name][:2])
    return out


def _spec(data: CalibrationData, opt: CalibrationOptions, mapping: CsvMapping | None = None,
          **kw: object) -> ModelSpec:
    extra: dict[str, object] = dict(plant_tau_s=opt.plant_tau_s, **kw)
    if mapping is not None:
        extra["bounds"] = _bounds(mapping, opt)
    if opt.fixed is not None:
        known = set(ModelSpec.for_data(data, anchor=False, region="two", plant_tau_s=opt.plant_tau_s).names())
        known |= set(ModelSpec.for_data(data, anchor=False, plant_tau_s=opt.plant_tau_s).names())
        unknown = sorted(set(opt.fixed) - known)
        if unknown:
            raise ValueError(f"cannot fix {unknown}: not parameters of the model; known: {sorted(known)}")
        names = ModelSpec.for_data(data, anchor=False, **extra).names()  # type: ignore[arg-type]
        extra["fixed"] = {k: v for k, v in opt.fixed.items() if k in names}
    return ModelSpec.for_data(data, **extra)  # type: ignore[arg-type]


def run_calibration(mapping: CsvMapping, out_dir: Path | None, options: CalibrationOptions = CalibrationOptions(),
                    ) -> CalibrationOutcome:
    """Calibrate the single-region model on a mapped CSV and (if ``out_dir``) write the report.

    Raises CalibrationDataError for unusable data (file, column and lines named).
    """
    opt = options
    data = load_series(mapping, min_days=opt.p + 1)
    spec = _spec(data, opt, mapping)
    log.info("fitting %s on all %d days (free: %s; fixed: %s)", spec.region, data.n_days, ", ".join(spec.free_names()),
             dict(spec.fixed) or "none")
    full = fit(data, spec)
    if opt.n_boot > 0:
        full = with_bootstrap(full, bootstrap(data, spec, full, n_boot=opt.n_boot, seed=opt.seed, progress=opt.progress))
    cv = cross_validate(data, spec, p=opt.p, n_folds=opt.n_folds, seed=opt.seed, exhaustive=opt.exhaustive,
                        progress=opt.progress)
    alternatives: list[Alternative] = []
    if opt.compare_solar and mapping.solar is not None:
        other = mapping.with_solar(not mapping.solar_enabled)
        d2 = load_series(other, min_days=opt.p + 1)
        s2 = _spec(d2, opt, other)
        log.info("alternative: solar extension %s", "on" if s2.solar else "off")
        cv2 = cross_validate(d2, s2, p=opt.p, n_folds=opt.n_folds, seed=opt.seed, exhaustive=opt.exhaustive,
                             progress=opt.progress)
        alternatives.append(Alternative(label=f"solar extension {'on' if s2.solar else 'off'}", cv=cv2, fit=fit(d2, s2)))
    two = None
    if opt.two_region:
        ts = _spec(data, opt, mapping, region="two", sensor=opt.sensor)
        log.info("two-region identifiability analysis (sensor %s)", opt.sensor)
        two = fit(data, ts, x0=None)
        bad = [e.name for e in two.estimates if e.name in ("c_oc_kj_k", "alpha_in_kw_k") and not e.identifiable]
        if bad:
            log.warning("two-region parameters %s are NOT identifiable from this data (condition number %.3g); "
                        "the paper's values are kept", bad, two.condition_number)
    files: dict[str, Path] = {}
    if out_dir is not None:
        inp = ReportInputs(data=data, fit=full, cv=cv, mapping_source=mapping.source,
                           heating_description=mapping.heating.describe() if mapping.heating else "",
                           two_region=two, alternatives=tuple(alternatives), n_boot=opt.n_boot, command=opt.command)
        name = opt.building_name or f"calibrated-{Path(data.source).stem}"
        files = write_report(Path(out_dir), inp, building_name=name, room_id=opt.room_id)
    return CalibrationOutcome(data=data, fit=full, cv=cv, two_region=two, alternatives=tuple(alternatives), files=files)
