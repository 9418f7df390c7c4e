"""Scenario files (TOML): what to simulate. Every service loads the same file and derives its
own part deterministically. Errors name the file and the field (ConfigError).

See docs/scenario-format.md for every key; deploy/scenarios/*.toml are worked examples.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from thermalsim.building import Building, ConfigError, load_building, toml_value as _val
from thermalsim.control.registry import SPECS, controller_spec
from thermalsim.physics.comfort import SEASON_BANDS_C, ComfortBand

TICK_S = 30
TICKS_PER_DAY = 86400 // TICK_S
PLANT_MODELS = ("two-region-conserving", "two-region-literal", "single-region")
CONTROLLER_KINDS = tuple(SPECS)     # declared in thermalsim/control/registry.py
UNCERTAINTY_LEVELS = ("none", "low", "medium", "high")


@dataclass(frozen=True)
class Scenario:
    path: str
    text: str                          # the TOML text exactly as read (recorded in the MCAP)
    name: str
    start_date: dt.date
    days: int
    seed: int
    season: str
    building: Building
    plant_model: str
    initial_temp_c: float
    reset_daily: bool
    warmup_days: int
    weather_source: str
    forecast_uncertainty: str
    occupancy_source: str
    occupancy_error_pct: float
    occupancy_pattern: int
    occupancy_tolerance_pct: float
    occupancy_pool_generated: int
    occupancy_actuals: str
    controller: str
    controller_options: dict[str, Any] = field(default_factory=dict)
    spot_enabled: bool = True
    decision_period_ticks: int = 20
    horizon_steps: int = 144
    output_dir: str = "runs"
    comfort_override: tuple[float, float] | None = None
    duration_h: float | None = None      # shorter than days*24 for quick runs (tests)
    services_table: str = "default"      # the services of the run: a table in deploy/services/ or a path

    @property
    def rooms(self) -> tuple[str, ...]:
        return self.building.room_ids

    @property
    def n_ticks(self) -> int:
        if self.duration_h is not None:
            return self.warmup_days * TICKS_PER_DAY + int(round(self.duration_h * 3600 / TICK_S))
        return (self.days + self.warmup_days) * TICKS_PER_DAY

    @property
    def sim_start(self) -> dt.datetime:
        """Local time at tick 0 (midnight of the first day, warm-up days included)."""
        return dt.datetime.combine(self.start_date - dt.timedelta(days=self.warmup_days), dt.time())

    @property
    def comfort_band(self) -> ComfortBand:
        if self.comfort_override is not None:
            return ComfortBand(*self.comfort_override)
        return ComfortBand.for_season(self.season)

    @property
    def run_id(self) -> str:
        """Deterministic id: name + hash of the scenario text (same scenario => same id)."""
        digest = hashlib.sha256(self.text.encode("utf-8")).hexdigest()[:10]
        safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in self.name)
        return f"{safe}-{digest}"

    @property
    def spot_mode(self) -> str:
        return "fan" if self.season == "summer" else "heater"


def _t(doc: Mapping[str, Any], name: str, path: str) -> Mapping[str, Any]:
    t = doc.get(name, {})
    if not isinstance(t, Mapping):
        raise ConfigError(path, name, "must be a table")
    return t


def _known(t: Mapping[str, Any], allowed: set[str], path: str, table: str) -> None:
    for k in t:
        if k not in allowed:
            raise ConfigError(path, f"{table}.{k}", f"unknown key; allowed: {sorted(allowed)}")


def bundled_building_path(name: str) -> Path:
    return Path(str(resources.files("thermalsim.deploy") / "buildings" / f"{name}.toml"))


def bundled_scenario_path(name: str) -> Path:
    return Path(str(resources.files("thermalsim.deploy") / "scenarios" / f"{name}.toml"))


def _resolve(ref: str, base: Path) -> Path:
    p = Path(ref)
    return p if p.is_absolute() else (base / p)


def scenario_from_text(text: str, path: str | Path = "<memory>") -> Scenario:
    path = str(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<syntax>", str(exc)) from None
    _known(doc, {"run", "building", "plant", "weather", "occupancy", "controller", "spot", "output", "comfort",
                 "services"}, path, "<top>")
    run = _t(doc, "run", path)
    _known(run, {"name", "start_date", "days", "seed", "season", "warmup_days", "duration_h"}, path, "run")
    name = _val(run, "name", str, path, "run.name")
    start = _val(run, "start_date", dt.date, path, "run.start_date")
    if isinstance(start, dt.datetime):
        raise ConfigError(path, "run.start_date", "must be a date (YYYY-MM-DD), not a date-time")
    days = _val(run, "days", int, path, "run.days", 1)
    if not 1 <= days <= 366:
        raise ConfigError(path, "run.days", f"must be in 1..366, got {days}")
    seed = _val(run, "seed", int, path, "run.seed", 0)
    if seed < 0:
        raise ConfigError(path, "run.seed", "must be >= 0")
    season = _val(run, "season", str, path, "run.season")
    if season not in SEASON_BANDS_C:
        raise ConfigError(path, "run.season", f"must be one of {sorted(SEASON_BANDS_C)}, got {season!r}")
    warmup = _val(run, "warmup_days", int, path, "run.warmup_days", 0)
    if not 0 <= warmup <= 7:
        raise ConfigError(path, "run.warmup_days", "must be in 0..7")
    duration_h = _val(run, "duration_h", float, path, "run.duration_h", float(days * 24))
    if not 0.5 <= duration_h <= days * 24 or (duration_h * 120) % 20:
        raise ConfigError(path, "run.duration_h", f"must be in 0.5..{days * 24} h and a whole number of 10 min")

    base = Path(path).parent if path != "<memory>" else Path.cwd()
    bt = _t(doc, "building", path)
    _known(bt, {"file"}, path, "building")
    bref = _val(bt, "file", str, path, "building.file", "paper-5-rooms")
    bpath = bundled_building_path(bref) if "/" not in bref and not bref.endswith(".toml") else _resolve(bref, base)
    if not bpath.exists():
        raise ConfigError(path, "building.file", f"no bundled building or file {bref!r} ({bpath})")
    building = load_building(bpath)

    pt = _t(doc, "plant", path)
    _known(pt, {"model", "initial_temp_c", "reset_daily"}, path, "plant")
    model = _val(pt, "model", str, path, "plant.model", "two-region-conserving")
    if model not in PLANT_MODELS:
        raise ConfigError(path, "plant.model", f"must be one of {list(PLANT_MODELS)}, got {model!r}")
    t0 = _val(pt, "initial_temp_c", float, path, "plant.initial_temp_c", 21.0)
    if not -30.0 <= t0 <= 50.0:
        raise ConfigError(path, "plant.initial_temp_c", f"{t0} is outside -30..50 degC")
    reset = _val(pt, "reset_daily", bool, path, "plant.reset_daily", True)

    wt = _t(doc, "weather", path)
    _known(wt, {"source", "forecast_uncertainty"}, path, "weather")
    wsrc = _val(wt, "source", str, path, "weather.source")
    if "/" in wsrc or "." in wsrc:
        wsrc = str(_resolve(wsrc, base))
    unc = _val(wt, "forecast_uncertainty", str, path, "weather.forecast_uncertainty", "none")
    if unc not in UNCERTAINTY_LEVELS:
        raise ConfigError(path, "weather.forecast_uncertainty", f"must be one of {list(UNCERTAINTY_LEVELS)}")

    ot = _t(doc, "occupancy", path)
    _known(ot, {"source", "error_pct", "pattern", "tolerance_pct", "pool_generated", "actuals"}, path, "occupancy")
    actuals = _val(ot, "actuals", str, path, "occupancy.actuals", "real")
    if actuals not in ("real", "eligible"):
        raise ConfigError(path, "occupancy.actuals", f"must be 'real' or 'eligible', got {actuals!r}")
    osrc = _val(ot, "source", str, path, "occupancy.source", "bundled")
    if "/" in osrc or osrc.endswith(".csv"):
        osrc = str(_resolve(osrc, base))
    err = _val(ot, "error_pct", float, path, "occupancy.error_pct", 0.0)
    if not 0.0 <= err <= 100.0:
        raise ConfigError(path, "occupancy.error_pct", f"must be in 0..100, got {err}")
    pattern = _val(ot, "pattern", int, path, "occupancy.pattern", 0)
    if not 0 <= pattern < 1000:
        raise ConfigError(path, "occupancy.pattern", "must be in 0..999")
    tol = _val(ot, "tolerance_pct", float, path, "occupancy.tolerance_pct", 1.0)
    if not 0.0 < tol <= 50.0:
        raise ConfigError(path, "occupancy.tolerance_pct", "must be in (0, 50]")
    pool_gen = _val(ot, "pool_generated", int, path, "occupancy.pool_generated", 2000)
    if not 0 <= pool_gen <= 100000:
        raise ConfigError(path, "occupancy.pool_generated", "must be in 0..100000")

    ct = _t(doc, "controller", path)
    _known(ct, {"kind", "options", "decision_period_s", "horizon_h"}, path, "controller")
    kind = _val(ct, "kind", str, path, "controller.kind")
    if kind not in CONTROLLER_KINDS:
        raise ConfigError(path, "controller.kind", f"must be one of {list(CONTROLLER_KINDS)}, got {kind!r}")
    options = ct.get("options", {})
    if not isinstance(options, Mapping):
        raise ConfigError(path, "controller.options", "must be a table")
    spec = controller_spec(kind)
    bad = spec.unknown_options(options)
    if bad:
        accepted = f"accepted: {sorted(spec.options)}" if spec.options else "it takes no options"
        raise ConfigError(path, f"controller.options.{bad[0]}",
                          f"controller {kind!r} has no option {bad[0]!r} ({accepted})")
    period_s = _val(ct, "decision_period_s", int, path, "controller.decision_period_s", 600)
    if period_s != 600:
        # the forecast rule (20 samples per interval) and the MPC's composed model are 10-min
        raise ConfigError(path, "controller.decision_period_s", f"only 600 s (the paper's 10 min) is supported, got {period_s}")
    horizon_h = _val(ct, "horizon_h", float, path, "controller.horizon_h", 24.0)
    if not 0.5 <= horizon_h <= 48.0:
        raise ConfigError(path, "controller.horizon_h", "must be in 0.5..48 h")
    horizon_steps = int(round(horizon_h * 3600 / period_s))

    st = _t(doc, "spot", path)
    _known(st, {"enabled"}, path, "spot")
    spot = _val(st, "enabled", bool, path, "spot.enabled", False)

    cf = _t(doc, "comfort", path)
    _known(cf, {"t_low_c", "t_high_c"}, path, "comfort")
    override = None
    if cf:
        lo = _val(cf, "t_low_c", float, path, "comfort.t_low_c")
        hi = _val(cf, "t_high_c", float, path, "comfort.t_high_c")
        if not lo < hi:
            raise ConfigError(path, "comfort.t_low_c", "must be below comfort.t_high_c")
        override = (lo, hi)

    svt = _t(doc, "services", path)
    _known(svt, {"table"}, path, "services")
    services_table = _val(svt, "table", str, path, "services.table", "default")
    if "/" in services_table or services_table.endswith(".toml"):
        services_table = str(_resolve(services_table, base))

    out = _t(doc, "output", path)
    _known(out, {"dir"}, path, "output")
    out_dir = _val(out, "dir", str, path, "output.dir", "runs")

    return Scenario(
        path=path, text=text, name=name, start_date=start, days=days, seed=seed, season=season,
        building=building, plant_model=model, initial_temp_c=t0, reset_daily=reset, warmup_days=warmup,
        weather_source=wsrc, forecast_uncertainty=unc, occupancy_source=osrc, occupancy_error_pct=err,
        occupancy_pattern=pattern, occupancy_tolerance_pct=tol, occupancy_pool_generated=pool_gen, occupancy_actuals=actuals,
        controller=kind, controller_options=dict(options), spot_enabled=spot,
        decision_period_ticks=period_s // TICK_S, horizon_steps=horizon_steps, output_dir=out_dir,
        comfort_override=override, duration_h=None if duration_h == days * 24 else duration_h,
        services_table=services_table,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario TOML: a path, or the name of a bundled scenario (e.g. 'winter-day')."""
    p = Path(path)
    if not p.exists() and "/" not in str(path) and not str(path).endswith(".toml"):
        p = bundled_scenario_path(str(path))
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(p, "<file>", f"cannot read: {exc.strerror}") from None
    return scenario_from_text(text, p.resolve())
