"""Building description: zones, rooms, per-room parameters and equipment limits, from TOML.

The default building is the paper's test building (§4.1): one AHU, one zone with one VAV box
and five rooms, the zone flow split equally between the rooms. Limits from docs/pitfalls.md (parameters the paper leaves to the original code).
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Mapping

import numpy as np

from thermalsim.physics.params import PAPER_PARAMS, PhysicalParams

DamperMode = Literal["equal-split", "per-room"]


class ConfigError(ValueError):
    """A building or scenario file is malformed: the message names the file and the field."""

    def __init__(self, path: str | Path | None, field_path: str, reason: str):
        self.path = str(path) if path is not None else "<memory>"
        self.field_path = field_path
        self.reason = reason
        super().__init__(f"{self.path}: field '{field_path}': {reason}")


@dataclass(frozen=True)
class Zone:
    """A VAV zone. ``damper = "equal-split"`` splits the zone flow equally between its rooms
    (the paper's 1/n_r in Eq. 1); ``"per-room"`` lets the controller set each room's flow."""

    id: str
    room_ids: tuple[str, ...]
    damper: DamperMode = "equal-split"
    min_flow_occupied_m3_s: float = 0.236   # zone flow >= 0.236 when any room occupied (docs/pitfalls.md)
    max_flow_m3_s: float = 4.0              # docs/pitfalls.md


@dataclass(frozen=True)
class AhuLimits:
    """Equipment limits of the AHU (original MPC, docs/pitfalls.md)."""

    supply_temp_min_c: float = 12.0
    supply_temp_max_c: float = 35.0
    recirc_min: float = 0.0
    recirc_max: float = 0.8


@dataclass(frozen=True)
class Building:
    name: str
    zones: tuple[Zone, ...]
    room_params: tuple[PhysicalParams, ...]     # one per room, in room order
    ahu_params: PhysicalParams                  # AHU-level constants (rho, sigma, eta, k_f)
    ahu: AhuLimits = field(default_factory=AhuLimits)
    room_temp_min_c: float = 18.0               # all regions, always (docs/pitfalls.md)
    room_temp_max_c: float = 28.0
    source: str = "<built-in>"

    @property
    def room_ids(self) -> tuple[str, ...]:
        return tuple(r for z in self.zones for r in z.room_ids)

    @property
    def n_rooms(self) -> int:
        return len(self.room_ids)

    def zone_index_of_rooms(self) -> np.ndarray:
        """Index of each room's zone, shape (n_rooms,)."""
        return np.array([zi for zi, z in enumerate(self.zones) for _ in z.room_ids], dtype=int)

    def stacked_params(self) -> PhysicalParams:
        """Per-room parameters as one PhysicalParams whose fields are arrays (n_rooms,)."""
        stacked: dict[str, Any] = {f.name: np.array([getattr(p, f.name) for p in self.room_params], dtype=float)
                                   for f in fields(PhysicalParams)}
        return PhysicalParams(**stacked)

    def room_flows_from_zone_flows(self, zone_flow_m3_s: np.ndarray) -> np.ndarray:
        """Equal split of each zone's flow between its rooms [m^3/s], shape (n_rooms,)."""
        out = []
        for z, vz in zip(self.zones, np.asarray(zone_flow_m3_s, dtype=float)):
            out.extend([vz / len(z.room_ids)] * len(z.room_ids))
        return np.array(out, dtype=float)


def toml_value(table: Mapping[str, Any], key: str, kind: type, path: Path | str | None, field_path: str,
               default: Any = ...) -> Any:
    """``table[key]`` checked to be of ``kind`` (ints accepted for floats; bools never for
    numbers; NaN refused), or ``default`` when absent; ConfigError naming file and field."""
    if key not in table:
        if default is ...:
            raise ConfigError(path, field_path, "is required but missing")
        return default
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if (isinstance(value, bool) and kind is not bool) or not isinstance(value, kind):
        raise ConfigError(path, field_path, f"must be of type {kind.__name__}, got {value!r}")
    if kind is float and value != value:
        raise ConfigError(path, field_path, "must not be NaN")
    return value


_get = toml_value   # short local name


def _params(table: Mapping[str, Any], base: PhysicalParams, path: Path | str | None, field_path: str) -> PhysicalParams:
    if not isinstance(table, Mapping):
        raise ConfigError(path, field_path, "must be a table")
    known = {f.name for f in fields(PhysicalParams)}
    for k, v in table.items():
        if k not in known:
            raise ConfigError(path, f"{field_path}.{k}", f"unknown parameter; known: {sorted(known)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
            raise ConfigError(path, f"{field_path}.{k}", f"must be a finite number, got {v!r}")
    try:
        return base.with_overrides(table)
    except ValueError as exc:
        raise ConfigError(path, field_path, str(exc)) from None


def building_from_dict(doc: Mapping[str, Any], path: Path | str | None = None) -> Building:
    """Validate a parsed building document; errors name the file and the field."""
    b = doc.get("building")
    if not isinstance(b, Mapping):
        raise ConfigError(path, "building", "a [building] table is required")
    name = _get(b, "name", str, path, "building.name")
    base = _params(doc.get("params", {}), PAPER_PARAMS, path, "params")
    limits_t = doc.get("limits", {})
    if not isinstance(limits_t, Mapping):
        raise ConfigError(path, "limits", "must be a table")
    ahu = AhuLimits(
        supply_temp_min_c=_get(limits_t, "supply_temp_min_c", float, path, "limits.supply_temp_min_c", 12.0),
        supply_temp_max_c=_get(limits_t, "supply_temp_max_c", float, path, "limits.supply_temp_max_c", 35.0),
        recirc_min=_get(limits_t, "recirc_min", float, path, "limits.recirc_min", 0.0),
        recirc_max=_get(limits_t, "recirc_max", float, path, "limits.recirc_max", 0.8),
    )
    if not ahu.supply_temp_min_c < ahu.supply_temp_max_c:
        raise ConfigError(path, "limits.supply_temp_min_c", "must be below limits.supply_temp_max_c")
    if not 0.0 <= ahu.recirc_min <= ahu.recirc_max <= 1.0:
        raise ConfigError(path, "limits.recirc_max", "need 0 <= recirc_min <= recirc_max <= 1")
    t_min = _get(limits_t, "room_temp_min_c", float, path, "limits.room_temp_min_c", 18.0)
    t_max = _get(limits_t, "room_temp_max_c", float, path, "limits.room_temp_max_c", 28.0)
    if not t_min < t_max:
        raise ConfigError(path, "limits.room_temp_min_c", "must be below limits.room_temp_max_c")
    zones_t = doc.get("zones")
    if not isinstance(zones_t, list) or not zones_t:
        raise ConfigError(path, "zones", "at least one [[zones]] entry is required")
    zones: list[Zone] = []
    room_params: list[PhysicalParams] = []
    seen: set[str] = set()
    for zi, zt in enumerate(zones_t):
        fp = f"zones[{zi}]"
        if not isinstance(zt, Mapping):
            raise ConfigError(path, fp, "must be a table")
        zid = _get(zt, "id", str, path, f"{fp}.id")
        damper = _get(zt, "damper", str, path, f"{fp}.damper", "equal-split")
        if damper not in ("equal-split", "per-room"):
            raise ConfigError(path, f"{fp}.damper", f"must be 'equal-split' or 'per-room', got {damper!r}")
        vmin = _get(zt, "min_flow_occupied_m3_s", float, path, f"{fp}.min_flow_occupied_m3_s", 0.236)
        vmax = _get(zt, "max_flow_m3_s", float, path, f"{fp}.max_flow_m3_s", 4.0)
        if not 0.0 <= vmin <= vmax:
            raise ConfigError(path, f"{fp}.max_flow_m3_s", f"need 0 <= min_flow_occupied_m3_s ({vmin}) <= max ({vmax})")
        rooms_t = zt.get("rooms")
        if not isinstance(rooms_t, list) or not rooms_t:
            raise ConfigError(path, f"{fp}.rooms", "at least one [[zones.rooms]] entry is required")
        ids = []
        for ri, rt in enumerate(rooms_t):
            rfp = f"{fp}.rooms[{ri}]"
            if not isinstance(rt, Mapping):
                raise ConfigError(path, rfp, "must be a table")
            rid = _get(rt, "id", str, path, f"{rfp}.id")
            if not rid or not all(c.isalnum() or c in "-_" for c in rid):
                raise ConfigError(path, f"{rfp}.id", f"room id must be non-empty [A-Za-z0-9_-], got {rid!r}")
            if rid in seen:
                raise ConfigError(path, f"{rfp}.id", f"duplicate room id {rid!r}")
            seen.add(rid)
            ids.append(rid)
            room_params.append(_params(rt.get("params", {}), base, path, f"{rfp}.params"))
        zones.append(Zone(id=zid, room_ids=tuple(ids), damper=damper, min_flow_occupied_m3_s=vmin, max_flow_m3_s=vmax))
    return Building(name=name, zones=tuple(zones), room_params=tuple(room_params), ahu_params=base, ahu=ahu,
                    room_temp_min_c=t_min, room_temp_max_c=t_max, source=str(path) if path else "<memory>")


def load_building(path: str | Path) -> Building:
    """Load and validate a building TOML file (format: docs/scenario-format.md, "Building files")."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(p, "<file>", f"cannot read: {exc.strerror}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, "<syntax>", str(exc)) from None
    return building_from_dict(doc, p)


def default_building_path() -> Path:
    return Path(str(resources.files("thermalsim.deploy") / "buildings" / "paper-5-rooms.toml"))


def paper_building() -> Building:
    """The paper's test building (1 zone, 1 VAV, 5 rooms, equal split)."""
    return load_building(default_building_path())
