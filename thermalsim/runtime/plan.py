"""The services of a run: a table in deploy/services/ (TOML), expanded for a scenario.

The runtime knows no service by name. A table lists rows::

    [[services]]
    name = "spot-{room}"                              # the service's name ({room} for per-room rows)
    core = "thermalsim.services.spot.core:SpotCore"   # module:class of its core
    for_each = "room"                                  # optional: one service per room of the building
    when = "spot.enabled"                              # optional: only if the scenario enables this
    module = "thermalsim.services.spot"                # optional: what ``python -m`` runs for it
    options = { ... }                                  # optional: passed to the core (ServiceContext)

A scenario picks its table with ``[services] table = "<bundled name or path>"`` (default
``"default"``). ``build_plan`` expands the rows, asks each core class for its declaration and
checks the connection graph (thermalsim.runtime.graph) - before any process starts.
"""
from __future__ import annotations

import importlib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Mapping

from thermalsim.building import ConfigError
from thermalsim.runtime.core import ServiceContext, ServiceCore
from thermalsim.runtime.declare import COORDINATOR, ServiceSpec
from thermalsim.runtime.graph import GraphError, RunGraph, resolve
from thermalsim.scenario import Scenario

#: scenario switches a row's ``when`` may name
WHEN: dict[str, Callable[[Scenario], bool]] = {
    "spot.enabled": lambda sc: sc.spot_enabled,
    "always": lambda sc: True,
}
FOR_EACH = ("room",)
ROW_KEYS = {"name", "core", "for_each", "when", "module", "options"}
GENERIC_MODULE = "thermalsim.runtime.shell"


@dataclass(frozen=True)
class ServiceRow:
    """One expanded row: a service of this run."""

    name: str
    core_ref: str
    module: str
    room: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)

    def core_class(self) -> type[ServiceCore]:
        mod_name, _, cls_name = self.core_ref.partition(":")
        try:
            cls = getattr(importlib.import_module(mod_name), cls_name)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(None, f"services.{self.name}.core", f"cannot import {self.core_ref!r}: {exc}") from None
        if not (isinstance(cls, type) and issubclass(cls, ServiceCore)):
            raise ConfigError(None, f"services.{self.name}.core", f"{self.core_ref!r} is not a ServiceCore")
        return cls

    def context(self, sc: Scenario, run_id: str, out_path: Path | None = None,
                services: tuple[str, ...] = ()) -> ServiceContext:
        return ServiceContext(scenario=sc, run_id=run_id, name=self.name, room=self.room, out_path=out_path,
                              options=dict(self.options), services=services)


@dataclass(frozen=True)
class Plan:
    """The run's services (rows), their declarations and the checked graph."""

    rows: tuple[ServiceRow, ...]
    graph: RunGraph
    table_path: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.rows)

    def row(self, name: str) -> ServiceRow:
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(f"no service {name!r} in this run; services: {list(self.names)}")

    def spec(self, name: str) -> ServiceSpec:
        return self.graph.spec(name)

    def make_core(self, name: str, sc: Scenario, run_id: str, out_path: str | Path | None = None) -> ServiceCore:
        row = self.row(name)
        ctx = row.context(sc, run_id, Path(out_path) if out_path is not None else None, self.names)
        return row.core_class()(ctx, self.spec(name))


def bundled_table_path(name: str) -> Path:
    return Path(str(resources.files("thermalsim.deploy") / "services" / f"{name}.toml"))


def table_path(sc: Scenario) -> Path:
    ref = sc.services_table
    if "/" in ref or ref.endswith(".toml"):
        p = Path(ref)
        return p if p.is_absolute() else Path(sc.path).parent / p
    return bundled_table_path(ref)


def load_rows(path: Path, sc: Scenario) -> tuple[ServiceRow, ...]:
    """Read a services table and expand it for a scenario (errors name the file and row)."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(path, "<file>", f"cannot read the services table: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<syntax>", str(exc)) from None
    table = doc.get("services")
    if not isinstance(table, list) or not table:
        raise ConfigError(path, "services", "must be a non-empty array of tables ([[services]])")
    rows: list[ServiceRow] = []
    for n, row in enumerate(table):
        where = f"services[{n}]"
        if not isinstance(row, dict):
            raise ConfigError(path, where, "must be a table")
        unknown = sorted(set(row) - ROW_KEYS)
        if unknown:
            raise ConfigError(path, f"{where}.{unknown[0]}", f"unknown key; allowed: {sorted(ROW_KEYS)}")
        for key in ("name", "core"):
            if not isinstance(row.get(key), str) or not row[key]:
                raise ConfigError(path, f"{where}.{key}", "is required (a string)")
        if ":" not in row["core"]:
            raise ConfigError(path, f"{where}.core", f"must be 'module:Class', got {row['core']!r}")
        when = row.get("when", "always")
        if when not in WHEN:
            raise ConfigError(path, f"{where}.when", f"must be one of {sorted(WHEN)}, got {when!r}")
        if not WHEN[when](sc):
            continue
        for_each = row.get("for_each")
        if for_each is not None and for_each not in FOR_EACH:
            raise ConfigError(path, f"{where}.for_each", f"must be one of {list(FOR_EACH)}, got {for_each!r}")
        options = row.get("options", {})
        if not isinstance(options, dict):
            raise ConfigError(path, f"{where}.options", "must be a table")
        module = row.get("module") or _default_module(row["core"])
        if for_each == "room":
            if "{room}" not in row["name"]:
                raise ConfigError(path, f"{where}.name", "a per-room row's name must contain '{room}'")
            rows += [ServiceRow(row["name"].replace("{room}", r), row["core"], module, r, options) for r in sc.rooms]
        else:
            rows.append(ServiceRow(row["name"], row["core"], module, None, options))
    names = [r.name for r in rows]
    for name in names:
        if names.count(name) > 1:
            raise ConfigError(path, "services", f"service name {name!r} appears more than once")
        if name == COORDINATOR:
            raise ConfigError(path, "services", f"'{COORDINATOR}' is the runtime's clock, not a service row")
    return tuple(rows)


def _default_module(core_ref: str) -> str:
    mod = core_ref.partition(":")[0]
    if mod.endswith(".core"):
        return mod[: -len(".core")]
    return GENERIC_MODULE


def build_plan(sc: Scenario, run_id: str | None = None) -> Plan:
    """Expand the scenario's services table, collect the declarations, check the graph."""
    path = table_path(sc)
    rows = load_rows(path, sc)
    rid = run_id or sc.run_id
    specs = []
    for row in rows:
        cls = row.core_class()
        spec = cls.declare(row.context(sc, rid, services=tuple(r.name for r in rows)))
        if spec.name != row.name:
            raise ConfigError(path, f"services.{row.name}", f"{row.core_ref} declares itself as {spec.name!r}")
        specs.append(spec)
    try:
        graph = resolve(specs)
    except GraphError as exc:
        raise ConfigError(path, "services", str(exc)) from None
    return Plan(rows=rows, graph=graph, table_path=str(path))


def make_core(name: str, sc: Scenario, run_id: str, out_path: str | Path | None = None) -> ServiceCore:
    """The core of service ``name`` of a scenario's run (the services table expanded and its
    graph checked first): for tools that need one core, e.g. the pre-flight checks."""
    return build_plan(sc, run_id).make_core(name, sc, run_id, out_path)
