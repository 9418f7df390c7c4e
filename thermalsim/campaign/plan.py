"""Campaign files (TOML) and the list of runs they expand to.

A campaign takes a base scenario and varies the start date, the strategy (a controller with
its options, with or without SPOT), the occupancy error level, the erroneous pattern and,
optionally, the weather-forecast uncertainty - the paper's protocol (§4.4: 25 days x
{schedule, reactive, NS, SA} x {0, 5, 10, 15, 20} % x 15 patterns). Every run is a complete
scenario TOML (so its run id and its recorded scenario are exactly what ran); at 0 % only one
pattern exists (the perfect prediction).

**Shared runs.** A strategy whose controller does not consume the occupancy forecast (its
declaration in thermalsim/control/registry.py, enforced when the Observation is built) cannot
depend on the error level or pattern; one that does not consume the weather forecast cannot
depend on the forecast uncertainty. Such a run is simulated once per (date, strategy) and its
result shared by the other rows; ``RunSpec.source`` names the run simulated for it.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from thermalsim.building import ConfigError
from thermalsim.control.registry import controller_spec
from thermalsim.control.registry import SPECS
from thermalsim.scenario import UNCERTAINTY_LEVELS, bundled_scenario_path

#: the nominal MPC variant: the paper's comfort bound (occupant heat counted) and no margins
NOMINAL_MPC_OPTIONS: dict[str, Any] = {"occupant_heat_comfort": "nominal", "comfort_margin_k": 0.0,
                                       "limit_margin_k": 0.0}
KEEP_MCAP = ("all", "failed", "none")
DAY_STARTS = ("reset", "warmup")
_NAME_OK = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-+")


@dataclass(frozen=True)
class Strategy:
    """A named strategy: controller + its options + SPOT on/off."""

    name: str
    controller: str
    spot: bool = False
    options: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    @property
    def reads_occupancy_forecast(self) -> bool:
        return controller_spec(self.controller).reads_forecast("occupancy_forecast")

    @property
    def reads_weather_forecast(self) -> bool:
        return controller_spec(self.controller).reads_forecast("weather_forecast_c")


#: strategies a campaign can name without defining them
BUILTIN_STRATEGIES: dict[str, Strategy] = {s.name: s for s in (
    Strategy("schedule", "schedule", description="the paper's schedule (§3.1); ignores the room limits at night"),
    Strategy("schedule-setback", "schedule-setback",
             description="the paper's schedule with a night set-back inside the room limits (fair baseline)"),
    Strategy("schedule-original", "schedule-original", description="the original code's 24-h schedule"),
    Strategy("reactive", "reactive", description="occupancy-reactive control (after Ardakanian et al.)"),
    Strategy("mpc-ns", "mpc-ns", description="MPC without SPOT (§3.3), ThermalSim's robust defaults"),
    Strategy("mpc-sa", "mpc-sa", spot=True, description="SPOT-aware MPC with SPOT (§3.4), robust defaults"),
    Strategy("mpc-ns-nominal", "mpc-ns", options=dict(NOMINAL_MPC_OPTIONS),
             description="MPC without SPOT, nominal comfort bound, no margins (the paper's formulation)"),
    Strategy("mpc-sa-nominal", "mpc-sa", spot=True, options=dict(NOMINAL_MPC_OPTIONS),
             description="SPOT-aware MPC with SPOT, nominal comfort bound, no margins"),
)}


@dataclass(frozen=True)
class RunSpec:
    date: dt.date
    strategy: str
    error_pct: float
    pattern: int
    weather_uncertainty: str = "none"
    source: str = ""          # key of the run simulated for this row ("" = this row itself)

    @property
    def key(self) -> str:
        w = "" if self.weather_uncertainty == "none" else f"_w{self.weather_uncertainty}"
        return f"{self.date.isoformat()}_{self.strategy}_e{self.error_pct:g}_p{self.pattern}{w}"

    @property
    def simulated(self) -> bool:
        return not self.source or self.source == self.key


def parse_run_key(key: str) -> tuple[str, str, float, int, str] | None:
    """``2016-01-04_mpc-ns_e15_p3[_wlow]`` -> (date, strategy, error %, pattern, weather level);
    None if ``key`` is not a campaign run key (the inverse of RunSpec.key)."""
    parts = key.split("_")
    if len(parts) not in (4, 5) or not parts[2].startswith("e") or not parts[3].startswith("p"):
        return None
    try:
        dt.date.fromisoformat(parts[0])
        e, pat = float(parts[2][1:]), int(parts[3][1:])
    except ValueError:
        return None
    weather = parts[4][1:] if len(parts) == 5 and parts[4].startswith("w") else "none"
    return parts[0], parts[1], e, pat, weather


@dataclass(frozen=True)
class Campaign:
    path: str
    name: str
    season: str
    base_doc: dict[str, Any]
    base_dir: Path
    strategies: dict[str, Strategy]
    runs: tuple[RunSpec, ...]
    workers: int
    output_dir: str
    day_start: str = "reset"
    seed_per_date: bool = True
    keep_mcap: str = "all"
    plots: bool = False

    @property
    def simulated_runs(self) -> tuple[RunSpec, ...]:
        return tuple(r for r in self.runs if r.simulated)

    def seed(self, date: dt.date) -> int:
        base = int(self.base_doc.get("run", {}).get("seed", 0))
        # a different actual-occupancy draw per date (the paper: each day its own occupancy),
        # shared by every strategy, level and pattern of that date (paired comparisons)
        return base + (date.toordinal() - dt.date(2000, 1, 1).toordinal()) if self.seed_per_date else base

    def scenario_text(self, spec: RunSpec) -> str:
        strat = self.strategies[spec.strategy]
        doc = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in self.base_doc.items()}
        doc["run"] = {**doc.get("run", {}), "name": f"{self.name}_{spec.key}", "start_date": spec.date,
                      "seed": self.seed(spec.date)}
        plant = dict(doc.get("plant", {}))
        if self.day_start == "warmup":
            doc["run"]["warmup_days"] = 1
            plant["reset_daily"] = False
        doc["plant"] = plant
        ctrl = {**doc.get("controller", {}), "kind": strat.controller}
        if strat.options:
            ctrl["options"] = {**ctrl.get("options", {}), **dict(strat.options)}
        doc["controller"] = ctrl
        doc["spot"] = {**doc.get("spot", {}), "enabled": strat.spot}
        doc["occupancy"] = {**doc.get("occupancy", {}), "error_pct": float(spec.error_pct), "pattern": spec.pattern}
        doc["weather"] = {**doc.get("weather", {}), "forecast_uncertainty": spec.weather_uncertainty}
        # relative paths in the base keep pointing where they did
        for table, key in (("building", "file"), ("weather", "source"), ("occupancy", "source")):
            v = doc.get(table, {}).get(key)
            if isinstance(v, str) and ("/" in v or v.endswith((".toml", ".csv", ".epw"))) and not Path(v).is_absolute():
                doc[table] = {**doc[table], key: str((self.base_dir / v).resolve())}
        if not doc["plant"]:
            del doc["plant"]
        return tomli_w.dumps(doc)

    def manifest(self) -> dict[str, Any]:
        """What a campaign folder records about its plan (campaign.json)."""
        return {
            "name": self.name, "season": self.season, "source": self.path, "day_start": self.day_start,
            "seed_per_date": self.seed_per_date, "keep_mcap": self.keep_mcap,
            "strategies": {n: {"controller": s.controller, "spot": s.spot, "options": dict(s.options),
                               "description": s.description,
                               "reads_occupancy_forecast": s.reads_occupancy_forecast,
                               "reads_weather_forecast": s.reads_weather_forecast}
                           for n, s in self.strategies.items()},
            "dates": sorted({r.date.isoformat() for r in self.runs}),
            "error_pct": sorted({r.error_pct for r in self.runs}),
            "n_runs": len(self.runs), "n_simulated": len(self.simulated_runs),
            "plan_hash": hashlib.sha256(json.dumps([r.key for r in self.runs]).encode()).hexdigest()[:12],
        }


def _dates(t: Mapping[str, Any], path: str) -> list[dt.date]:
    if "dates" in t:
        ds = t["dates"]
        if not isinstance(ds, list) or not ds or not all(isinstance(d, dt.date) for d in ds):
            raise ConfigError(path, "campaign.dates", "must be a non-empty list of dates (YYYY-MM-DD)")
        return list(ds)
    start = t.get("first_date")
    count = t.get("n_days")
    if not isinstance(start, dt.date) or not isinstance(count, int) or count < 1:
        raise ConfigError(path, "campaign.dates", "give 'dates = [...]' or 'first_date' and 'n_days'")
    weekdays = t.get("weekdays_only", True)
    out: list[dt.date] = []
    d = start
    while len(out) < count:
        if not weekdays or d.weekday() < 5:
            out.append(d)
        d += dt.timedelta(days=1)
    return out


def _strategy(name: str, t: Any, path: str) -> Strategy:
    where = f"strategy.{name}"
    if not set(name) <= _NAME_OK:
        raise ConfigError(path, where, "strategy names may use letters, digits, '-' and '+' only")
    if not isinstance(t, Mapping):
        raise ConfigError(path, where, "must be a table")
    allowed = {"controller", "spot", "options", "description"}
    for k in t:
        if k not in allowed:
            raise ConfigError(path, f"{where}.{k}", f"unknown key; allowed: {sorted(allowed)}")
    ctrl = t.get("controller")
    if not isinstance(ctrl, str) or ctrl not in SPECS:     # the registry as it is now (a controller is its row)
        raise ConfigError(path, f"{where}.controller", f"unknown controller {ctrl!r}; known: {list(SPECS)}")
    options = t.get("options", {})
    if not isinstance(options, Mapping):
        raise ConfigError(path, f"{where}.options", "must be a table")
    bad = controller_spec(ctrl).unknown_options(options)
    if bad:
        raise ConfigError(path, f"{where}.options.{bad[0]}", f"controller {ctrl!r} has no option {bad[0]!r}")
    spot = t.get("spot", False)
    if not isinstance(spot, bool):
        raise ConfigError(path, f"{where}.spot", "must be true or false")
    return Strategy(name, ctrl, spot, dict(options), str(t.get("description", "")))


def _choice(t: Mapping[str, Any], key: str, choices: tuple[str, ...], default: str, path: str) -> str:
    v = t.get(key, default)
    if v not in choices:
        raise ConfigError(path, f"campaign.{key}", f"must be one of {list(choices)}, got {v!r}")
    return str(v)


def load_campaign(path: str | Path) -> Campaign:
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(p, "<file>", f"cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, "<syntax>", str(exc)) from None
    sp = str(p)
    for k in doc:
        if k not in ("campaign", "strategy"):
            raise ConfigError(sp, k, "unknown table; allowed: [campaign], [strategy.<name>]")
    t = doc.get("campaign")
    if not isinstance(t, Mapping):
        raise ConfigError(sp, "campaign", "a [campaign] table is required")
    allowed = {"name", "base", "dates", "first_date", "n_days", "weekdays_only", "strategies", "error_pct", "patterns",
               "workers", "output_dir", "weather_uncertainty", "day_start", "seed_per_date", "keep_mcap", "plots"}
    for k in ("spot_with", "controllers"):       # the format before named strategies
        if k in t:
            raise ConfigError(sp, f"campaign.{k}", "replaced by 'strategies' (names of [strategy.<name>] tables or "
                              f"built-in strategies {sorted(BUILTIN_STRATEGIES)}; see docs/campaigns.md)")
    for k in t:
        if k not in allowed:
            raise ConfigError(sp, f"campaign.{k}", f"unknown key; allowed: {sorted(allowed)}")
    name = t.get("name")
    if not isinstance(name, str) or not name or not set(name) <= _NAME_OK | {"_", "."}:
        raise ConfigError(sp, "campaign.name", "is required (letters, digits, '-', '_', '.')")
    base = t.get("base")
    if not isinstance(base, str):
        raise ConfigError(sp, "campaign.base", "is required: a scenario path or bundled name")
    bpath = (p.parent / base) if ("/" in base or base.endswith(".toml")) else bundled_scenario_path(base)
    if not bpath.exists():
        raise ConfigError(sp, "campaign.base", f"no such scenario {base!r}")
    base_doc = tomllib.loads(bpath.read_text(encoding="utf-8"))
    season = str(base_doc.get("run", {}).get("season", ""))

    defined = doc.get("strategy", {})
    if not isinstance(defined, Mapping):
        raise ConfigError(sp, "strategy", "must hold [strategy.<name>] tables")
    strategies: dict[str, Strategy] = {}
    names = t.get("strategies", ["schedule", "reactive", "mpc-ns", "mpc-sa"])
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ConfigError(sp, "campaign.strategies", "must be a non-empty list of strategy names")
    for n in names:
        if n in defined:
            strategies[n] = _strategy(n, defined[n], sp)
        elif n in BUILTIN_STRATEGIES:
            strategies[n] = BUILTIN_STRATEGIES[n]
        else:
            raise ConfigError(sp, "campaign.strategies", f"unknown strategy {n!r}: define [strategy.{n}] or use one of "
                              f"{sorted(BUILTIN_STRATEGIES)}")
    for n in defined:
        if n not in strategies:
            raise ConfigError(sp, f"strategy.{n}", "defined but not listed in campaign.strategies")

    errors = t.get("error_pct", [0, 5, 10, 15, 20])
    if not isinstance(errors, list) or not errors or any(isinstance(e, bool) or not isinstance(e, (int, float))
                                                        or not 0 <= e <= 100 for e in errors):
        raise ConfigError(sp, "campaign.error_pct", "must be a list of levels in 0..100")
    errors = [float(e) for e in errors]
    patterns = t.get("patterns", 15)
    if not isinstance(patterns, int) or not 1 <= patterns <= 15:
        raise ConfigError(sp, "campaign.patterns", "must be 1..15")
    workers = t.get("workers", 2)
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(sp, "campaign.workers", "must be >= 1")
    weather = t.get("weather_uncertainty", ["none"])
    if not isinstance(weather, list) or not weather or any(w not in UNCERTAINTY_LEVELS for w in weather):
        raise ConfigError(sp, "campaign.weather_uncertainty", f"must be a list of {list(UNCERTAINTY_LEVELS)}")
    day_start = _choice(t, "day_start", DAY_STARTS, "reset", sp)
    keep = _choice(t, "keep_mcap", KEEP_MCAP, "all", sp)
    for key in ("seed_per_date", "plots", "weekdays_only"):
        if key in t and not isinstance(t[key], bool):
            raise ConfigError(sp, f"campaign.{key}", "must be true or false")

    runs: list[RunSpec] = []
    first_of_group: dict[tuple[Any, ...], str] = {}
    for d in _dates(t, sp):
        for sname, strat in strategies.items():
            for w in weather:
                for e in errors:
                    for pattern in ([0] if e == 0 else range(patterns)):
                        spec = RunSpec(d, sname, e, pattern, w)
                        group = (d, sname, (e, pattern) if strat.reads_occupancy_forecast else None,
                                 w if strat.reads_weather_forecast else None)
                        source = first_of_group.setdefault(group, spec.key)
                        runs.append(RunSpec(d, sname, e, pattern, w, source=source))
    return Campaign(path=sp, name=name, season=season, base_doc=base_doc, base_dir=bpath.parent,
                    strategies=strategies, runs=tuple(runs), workers=workers,
                    output_dir=str(t.get("output_dir", "campaigns")), day_start=day_start,
                    seed_per_date=bool(t.get("seed_per_date", True)), keep_mcap=keep, plots=bool(t.get("plots", False)))
