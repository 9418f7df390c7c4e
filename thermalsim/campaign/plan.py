"""Campaign files (TOML) and the list of runs they expand to.

A campaign takes a base scenario and varies the start date, the controller (with or without
SPOT), the occupancy error level and the erroneous pattern - the paper's protocol (§4.4:
25 days x {schedule, reactive, NS, SA} x {0, 5, 10, 15, 20} % x 15 patterns). Every run is
a complete scenario TOML written out (so its run id and its recorded scenario are exactly
what ran); at 0 % only one pattern exists (the perfect prediction).
"""
from __future__ import annotations

import datetime as dt
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from thermalsim.building import ConfigError
from thermalsim.scenario import CONTROLLER_KINDS, bundled_scenario_path


@dataclass(frozen=True)
class RunSpec:
    date: dt.date
    controller: str
    spot: bool
    error_pct: float
    pattern: int

    @property
    def key(self) -> str:
        spot = "spot" if self.spot else "nospot"
        return f"{self.date.isoformat()}_{self.controller}_{spot}_e{self.error_pct:g}_p{self.pattern}"


@dataclass(frozen=True)
class Campaign:
    path: str
    name: str
    base_doc: dict[str, Any]
    base_dir: Path
    runs: tuple[RunSpec, ...]
    workers: int
    output_dir: str

    def scenario_text(self, spec: RunSpec) -> str:
        doc = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in self.base_doc.items()}
        doc.setdefault("run", {})
        doc["run"] = {**doc["run"], "name": f"{self.name}_{spec.key}", "start_date": spec.date}
        doc["controller"] = {**doc.get("controller", {}), "kind": spec.controller}
        doc["spot"] = {**doc.get("spot", {}), "enabled": spec.spot}
        doc["occupancy"] = {**doc.get("occupancy", {}), "error_pct": float(spec.error_pct), "pattern": spec.pattern}
        # relative paths in the base keep pointing where they did
        for table, key in (("building", "file"), ("weather", "source"), ("occupancy", "source")):
            v = doc.get(table, {}).get(key)
            if isinstance(v, str) and ("/" in v or v.endswith((".toml", ".csv", ".epw"))) and not Path(v).is_absolute():
                doc[table] = {**doc[table], key: str((self.base_dir / v).resolve())}
        return tomli_w.dumps(doc)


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


def load_campaign(path: str | Path) -> Campaign:
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(p, "<file>", f"cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, "<syntax>", str(exc)) from None
    sp = str(p)
    t = doc.get("campaign")
    if not isinstance(t, Mapping):
        raise ConfigError(sp, "campaign", "a [campaign] table is required")
    allowed = {"name", "base", "dates", "first_date", "n_days", "weekdays_only", "controllers", "spot_with",
               "error_pct", "patterns", "workers", "output_dir"}
    for k in t:
        if k not in allowed:
            raise ConfigError(sp, f"campaign.{k}", f"unknown key; allowed: {sorted(allowed)}")
    name = t.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(sp, "campaign.name", "is required")
    base = t.get("base")
    if not isinstance(base, str):
        raise ConfigError(sp, "campaign.base", "is required: a scenario path or bundled name")
    bpath = (p.parent / base) if ("/" in base or base.endswith(".toml")) else bundled_scenario_path(base)
    if not bpath.exists():
        raise ConfigError(sp, "campaign.base", f"no such scenario {base!r}")
    base_doc = tomllib.loads(bpath.read_text(encoding="utf-8"))
    controllers = t.get("controllers", ["schedule", "reactive", "mpc-ns", "mpc-sa"])
    for c in controllers:
        if c not in CONTROLLER_KINDS:
            raise ConfigError(sp, "campaign.controllers", f"unknown controller {c!r}; known: {list(CONTROLLER_KINDS)}")
    spot_with = t.get("spot_with", ["mpc-sa"])
    if not isinstance(spot_with, list) or any(c not in CONTROLLER_KINDS for c in spot_with):
        raise ConfigError(sp, "campaign.spot_with", f"must list known controllers {list(CONTROLLER_KINDS)}, got {spot_with!r}")
    errors = [float(e) for e in t.get("error_pct", [0, 5, 10, 15, 20])]
    if any(not 0 <= e <= 100 for e in errors):
        raise ConfigError(sp, "campaign.error_pct", "levels must be in 0..100")
    patterns = t.get("patterns", 15)
    if not isinstance(patterns, int) or not 1 <= patterns <= 15:
        raise ConfigError(sp, "campaign.patterns", "must be 1..15")
    workers = t.get("workers", 2)
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(sp, "campaign.workers", "must be >= 1")
    runs = []
    for d in _dates(t, sp):
        for c in controllers:
            for e in errors:
                for k in ([0] if e == 0 else range(patterns)):
                    runs.append(RunSpec(d, c, c in spot_with, e, k))
    return Campaign(path=sp, name=name, base_doc=base_doc, base_dir=bpath.parent, runs=tuple(runs), workers=workers,
                    output_dir=str(t.get("output_dir", "campaigns")))
