"""The point map: which BACnet object of the building carries each field the plant's place on
the bus needs, in which unit, with which safe bounds (docs/bms.md).

A point map is a TOML file::

    [device]
    address = "127.0.0.1:47809"      # BACnet/IP address of the building's device (host:port)
    instance = 599                  # its device object instance (checked at start-up)
    priority = 10                   # write priority for every command point (8..16)

    [[points]]
    field = "rooms.room1.t_room_c"  # the bus field (FIELDS below)
    object = "analogInput:101"      # BACnet object type and instance
    unit = "degreesCelsius"         # BACnet engineering unit the device reports
    valid_min = 5.0                 # a reading outside [valid_min, valid_max] is a fault [bus unit]
    valid_max = 40.0

    [[points]]
    field = "ahu.supply_temp_sp_c"
    object = "analogValue:1"
    unit = "degreesCelsius"
    min = 12.0                      # every write is clamped into [min, max] [bus unit]
    max = 35.0
    max_rate_per_min = 2.0          # and moves at most this much per minute [bus unit/min]

Bus units are fixed per field (degC, m^3/s, kW, kWh, fraction, m/s); a point may be in any
unit of the same dimension (``UNITS``) and is converted at the edge: bus = raw * scale + offset.
``load_point_map`` checks the file alone (unknown keys, fields, units, bounds, the rooms and
zones of the building) and raises ``ConfigError`` naming the file and the field; the checks
against the device itself (unknown object, wrong unit, unwritable point) are
``device_problems``, run by the adapter before it writes anything.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Mapping

from thermalsim.building import Building, ConfigError, toml_value

Dimension = Literal["temperature", "flow", "power", "energy", "fraction", "speed", "time"]
Direction = Literal["read", "write"]

#: BACnet engineering units accepted per dimension: name -> (scale, offset) to the bus unit
UNITS: dict[Dimension, dict[str, tuple[float, float]]] = {
    "temperature": {"degreesCelsius": (1.0, 0.0), "degreesKelvin": (1.0, -273.15),
                    "degreesFahrenheit": (5.0 / 9.0, -32.0 * 5.0 / 9.0)},
    "flow": {"cubicMetersPerSecond": (1.0, 0.0), "litersPerSecond": (1e-3, 0.0),
             "cubicMetersPerHour": (1.0 / 3600.0, 0.0), "cubicFeetPerMinute": (0.3048 ** 3 / 60.0, 0.0)},
    "power": {"kilowatts": (1.0, 0.0), "watts": (1e-3, 0.0)},
    "energy": {"kilowattHours": (1.0, 0.0), "wattHours": (1e-3, 0.0), "megawattHours": (1e3, 0.0)},
    "fraction": {"noUnits": (1.0, 0.0), "percent": (0.01, 0.0)},
    "speed": {"metersPerSecond": (1.0, 0.0)},
    "time": {"seconds": (1.0, 0.0)},
}
BUS_UNIT: dict[Dimension, str] = {"temperature": "degC", "flow": "m3/s", "power": "kW", "energy": "kWh",
                                  "fraction": "-", "speed": "m/s", "time": "s"}
#: default plausible range of a reading per dimension [bus unit] (a reading outside is a fault)
DEFAULT_VALID: dict[Dimension, tuple[float, float]] = {
    "temperature": (-50.0, 80.0), "flow": (0.0, 20.0), "power": (0.0, 10000.0), "energy": (0.0, 1e12),
    "fraction": (0.0, 1.0), "speed": (0.0, 5.0), "time": (0.0, 1e12)}

OBJECT_TYPES = ("analogInput", "analogOutput", "analogValue", "largeAnalogValue")
COMMANDABLE_TYPES = ("analogOutput", "analogValue")
#: write priorities ThermalSim accepts (BACnet Table 19-2: 1-2 life safety, 5 critical
#: equipment, 6 minimum on/off and 3, 4, 7 are below what a supervisory program may take)
PRIORITY_RANGE = (8, 16)


@dataclass(frozen=True)
class FieldSpec:
    """A bus field a point can carry: its dimension and direction, and who needs it."""

    dimension: Dimension
    direction: Direction
    description: str


#: field templates; <room> and <zone> stand for each room / zone id of the building
FIELDS: dict[str, FieldSpec] = {
    "rooms.<room>.t_room_c": FieldSpec("temperature", "read", "room-air temperature (thermostat): RoomStates.t_un_c"),
    "rooms.<room>.t_desk_c": FieldSpec("temperature", "read", "occupied-zone temperature at the desk: RoomStates.t_oc_c"),
    "rooms.<room>.flow_m3_s": FieldSpec("flow", "read", "supply-air flow delivered into the room"),
    "ahu.t_return_c": FieldSpec("temperature", "read", "return-air temperature"),
    "ahu.supply_temp_c": FieldSpec("temperature", "read", "supply-air temperature delivered"),
    "ahu.recirc_fraction": FieldSpec("fraction", "read", "recirculated fraction delivered (mixing damper)"),
    "ahu.t_mixed_c": FieldSpec("temperature", "read", "mixed-air temperature"),
    "ahu.t_coil_c": FieldSpec("temperature", "read", "cooling-coil leaving temperature"),
    "ahu.t_out_c": FieldSpec("temperature", "read", "outdoor-air temperature at the AHU"),
    "ahu.power_kw": FieldSpec("power", "read", "total HVAC electrical power (mean over the last tick)"),
    "ahu.energy_kwh": FieldSpec("energy", "read", "HVAC energy meter (cumulative)"),
    "ahu.heating_kw": FieldSpec("power", "read", "heating-coil power"),
    "ahu.cooling_kw": FieldSpec("power", "read", "cooling-coil power"),
    "ahu.fan_kw": FieldSpec("power", "read", "supply-fan power"),
    "ahu.spot_heater_kw": FieldSpec("power", "read", "SPOT heater power, all rooms"),
    "ahu.supply_temp_sp_c": FieldSpec("temperature", "write", "supply-air temperature set point u"),
    "ahu.recirc_sp": FieldSpec("fraction", "write", "recirculated fraction set point r (mixing damper)"),
    "rooms.<room>.flow_sp_m3_s": FieldSpec("flow", "write", "room supply-flow set point (per-room VAV damper)"),
    "zones.<zone>.flow_sp_m3_s": FieldSpec("flow", "write", "zone supply-flow set point (one VAV per zone)"),
    "rooms.<room>.heater_duty_sp": FieldSpec("fraction", "write", "SPOT heater duty (SPOT on the BMS)"),
    "rooms.<room>.fan_speed_sp_m_s": FieldSpec("speed", "write", "SPOT fan air speed (SPOT on the BMS)"),
    "clock.sim_time_s": FieldSpec("time", "read",
                                  "virtual buildings only: simulated time of the state on display (freshness)"),
    "clock.sim_epoch_s": FieldSpec("time", "write",
                                   "virtual buildings only: Unix time of tick 0 (starts the building's clock)"),
}

_OBJECT_RE = re.compile(r"^\s*([A-Za-z-]+)\s*[:,]\s*(\d+)\s*$")
_DEVICE_KEYS = {"address", "instance", "priority", "local_address", "apdu_timeout_s", "apdu_retries",
                "read_multiple", "description"}
_POINT_KEYS = {"field", "object", "property", "unit", "valid_min", "valid_max", "stale_after_s", "min", "max",
               "max_rate_per_min", "priority", "description"}
_TOP_KEYS = {"device", "points", "watchdog", "readings", "description"}


def _camel(name: str) -> str:
    parts = name.replace("_", "-").split("-")
    return parts[0][:1].lower() + parts[0][1:] + "".join(p[:1].upper() + p[1:] for p in parts[1:])


def normalise_unit(name: str) -> str:
    """'degrees-celsius', 'degreesCelsius', 'DEGREES_CELSIUS' -> 'degreescelsius'."""
    return name.replace("-", "").replace("_", "").replace(" ", "").lower()


def parse_object(text: str) -> tuple[str, int]:
    """'analogValue:1' or 'analog-value,1' -> ('analogValue', 1); ValueError if not one of OBJECT_TYPES."""
    m = _OBJECT_RE.match(text)
    if not m:
        raise ValueError(f"{text!r} is not 'objectType:instance' (e.g. 'analogValue:1')")
    kind, inst = _camel(m.group(1)), int(m.group(2))
    if kind not in OBJECT_TYPES:
        raise ValueError(f"object type {kind!r} is not one ThermalSim reads or writes ({', '.join(OBJECT_TYPES)})")
    if not 0 <= inst < 2 ** 22:
        raise ValueError(f"instance {inst} is outside 0..4194303")
    return kind, inst


@dataclass(frozen=True)
class Point:
    """One mapped point. Bounds and rates are in the bus unit of its field."""

    field: str                    # concrete bus field, e.g. "rooms.room1.t_room_c"
    template: str                 # its FIELDS key, e.g. "rooms.<room>.t_room_c"
    object_type: str              # e.g. "analogValue"
    instance: int
    prop: str                     # BACnet property, usually "presentValue"
    unit: str                     # BACnet engineering unit name, as in UNITS
    index: int                    # position in the file's [[points]] (for messages)
    valid_min: float = -math.inf  # reading: plausible range [bus unit]
    valid_max: float = math.inf
    stale_after_s: float | None = None   # reading: unchanged this long (run time) = stuck sensor [s]
    min: float = -math.inf        # write: safe bounds [bus unit]
    max: float = math.inf
    max_rate_per_min: float | None = None   # write: largest move per minute [bus unit/min]
    priority: int = 10            # write priority (1 highest .. 16)
    description: str = ""

    @property
    def spec(self) -> FieldSpec:
        return FIELDS[self.template]

    @property
    def direction(self) -> Direction:
        return self.spec.direction

    @property
    def object_id(self) -> str:
        """bacpypes3 form, e.g. 'analogValue,1'."""
        return f"{self.object_type},{self.instance}"

    @property
    def name(self) -> str:
        """How faults name the point: bus field and BACnet object."""
        return f"{self.field} ({self.object_type}:{self.instance})"

    @property
    def commandable(self) -> bool:
        return self.object_type in COMMANDABLE_TYPES and self.template != "clock.sim_epoch_s"

    def to_bus(self, raw: float) -> float:
        scale, offset = UNITS[self.spec.dimension][self.unit]
        return raw * scale + offset

    def from_bus(self, value: float) -> float:
        scale, offset = UNITS[self.spec.dimension][self.unit]
        return (value - offset) / scale


@dataclass(frozen=True)
class DeviceSettings:
    address: str                  # "host:port" of the building's BACnet/IP device
    instance: int | None          # device object instance, checked at start-up when given
    priority: int                 # default write priority
    local_address: str            # the adapter's own BACnet/IP address, "host/prefix:port"
    apdu_timeout_s: float         # per request
    apdu_retries: int
    read_multiple: bool           # ReadPropertyMultiple (else one ReadProperty per point)


@dataclass(frozen=True)
class PointMap:
    path: str
    device: DeviceSettings
    points: tuple[Point, ...]
    watchdog_periods: int         # relinquish after this many decision periods without a command
    max_hold_ticks: int           # a bad reading is replaced by the last good one this many ticks at most
    rooms: tuple[str, ...]
    zones: tuple[str, ...]

    def get(self, field_name: str) -> Point | None:
        for p in self.points:
            if p.field == field_name:
                return p
        return None

    def has(self, field_name: str) -> bool:
        return self.get(field_name) is not None

    @property
    def reads(self) -> tuple[Point, ...]:
        return tuple(p for p in self.points if p.direction == "read")

    @property
    def writes(self) -> tuple[Point, ...]:
        return tuple(p for p in self.points if p.direction == "write" and p.template != "clock.sim_epoch_s")

    @property
    def has_desk_temperatures(self) -> bool:
        return all(self.has(f"rooms.{r}.t_desk_c") for r in self.rooms)

    @property
    def flow_per_room(self) -> bool:
        return all(self.has(f"rooms.{r}.flow_sp_m3_s") for r in self.rooms)

    @property
    def spot_on_bms(self) -> bool:
        return all(self.has(f"rooms.{r}.heater_duty_sp") for r in self.rooms)


def bundled_point_map_path(name: str) -> Path:
    return Path(str(resources.files("thermalsim.deploy") / "bms" / f"{name}.toml"))


def resolve_point_map(ref: str, base: Path) -> Path:
    """A bundled point-map name or a path relative to ``base`` (the scenario's folder)."""
    if "/" not in ref and not ref.endswith(".toml"):
        return bundled_point_map_path(ref)
    p = Path(ref)
    return p if p.is_absolute() else base / p


def _template_of(field_name: str, building: Building) -> str | None:
    parts = field_name.split(".")
    if len(parts) == 3 and parts[0] == "rooms" and parts[1] in building.room_ids:
        return f"rooms.<room>.{parts[2]}"
    if len(parts) == 3 and parts[0] == "zones" and parts[1] in {z.id for z in building.zones}:
        return f"zones.<zone>.{parts[2]}"
    return field_name


def _point(raw: Any, i: int, path: Path, building: Building, default_priority: int) -> Point:
    where = f"points[{i}]"
    if not isinstance(raw, Mapping):
        raise ConfigError(path, where, "must be a table ([[points]])")
    unknown = sorted(set(raw) - _POINT_KEYS)
    if unknown:
        raise ConfigError(path, f"{where}.{unknown[0]}", f"unknown key; allowed: {sorted(_POINT_KEYS)}")
    fname = toml_value(raw, "field", str, path, f"{where}.field")
    template = _template_of(fname, building)
    if template not in FIELDS:
        parts = fname.split(".")
        if len(parts) == 3 and parts[0] in ("rooms", "zones") and f"{parts[0]}.<{parts[0][:-1]}>.{parts[2]}" in FIELDS:
            ids = building.room_ids if parts[0] == "rooms" else tuple(z.id for z in building.zones)
            raise ConfigError(path, f"{where}.field", f"{parts[1]!r} is not a {parts[0][:-1]} of building "
                                                      f"{building.name} ({', '.join(ids)})")
        raise ConfigError(path, f"{where}.field", f"unknown field {fname!r}; known: {sorted(FIELDS)}")
    spec = FIELDS[template]
    try:
        kind, inst = parse_object(toml_value(raw, "object", str, path, f"{where}.object"))
    except ValueError as exc:
        raise ConfigError(path, f"{where}.object", str(exc)) from None
    unit = toml_value(raw, "unit", str, path, f"{where}.unit")
    known = UNITS[spec.dimension]
    match = {normalise_unit(u): u for u in known}.get(normalise_unit(unit))
    if match is None:
        raise ConfigError(path, f"{where}.unit", f"{unit!r} is not a {spec.dimension} unit ThermalSim converts "
                                                 f"for {fname}; use one of {sorted(known)} (bus unit "
                                                 f"{BUS_UNIT[spec.dimension]})")
    prop = toml_value(raw, "property", str, path, f"{where}.property", "presentValue")
    desc = toml_value(raw, "description", str, path, f"{where}.description", "")
    if spec.direction == "read":
        for key in ("min", "max", "max_rate_per_min", "priority"):
            if key in raw:
                raise ConfigError(path, f"{where}.{key}", f"applies to command points only; {fname} is a reading")
        lo_d, hi_d = DEFAULT_VALID[spec.dimension]
        lo = toml_value(raw, "valid_min", float, path, f"{where}.valid_min", lo_d)
        hi = toml_value(raw, "valid_max", float, path, f"{where}.valid_max", hi_d)
        if not lo < hi:
            raise ConfigError(path, f"{where}.valid_max", f"must be above valid_min ({lo}), got {hi}")
        stale = toml_value(raw, "stale_after_s", float, path, f"{where}.stale_after_s", None) \
            if "stale_after_s" in raw else None
        if stale is not None and stale <= 0:
            raise ConfigError(path, f"{where}.stale_after_s", f"must be > 0 s, got {stale}")
        if kind not in OBJECT_TYPES:
            raise ConfigError(path, f"{where}.object", f"cannot read {kind}")
        return Point(fname, template, kind, inst, prop, match, i, valid_min=lo, valid_max=hi, stale_after_s=stale,
                     description=desc)
    for key in ("valid_min", "valid_max", "stale_after_s"):
        if key in raw:
            raise ConfigError(path, f"{where}.{key}", f"applies to readings only; {fname} is a command point")
    if template == "clock.sim_epoch_s":
        if kind != "largeAnalogValue":
            raise ConfigError(path, f"{where}.object", "the virtual building's clock is a largeAnalogValue "
                                                       f"(a double-precision Unix time), got {kind}")
        return Point(fname, template, kind, inst, prop, match, i, description=desc)
    if kind not in COMMANDABLE_TYPES:
        raise ConfigError(path, f"{where}.object", f"{fname} is a command: it must be a commandable "
                                                   f"{' or '.join(COMMANDABLE_TYPES)}, not {kind}")
    lo = toml_value(raw, "min", float, path, f"{where}.min")
    hi = toml_value(raw, "max", float, path, f"{where}.max")
    if not lo <= hi:
        raise ConfigError(path, f"{where}.max", f"must be >= min ({lo}), got {hi}")
    rate = toml_value(raw, "max_rate_per_min", float, path, f"{where}.max_rate_per_min", None) \
        if "max_rate_per_min" in raw else None
    if rate is not None and rate <= 0:
        raise ConfigError(path, f"{where}.max_rate_per_min", f"must be > 0, got {rate}")
    prio = toml_value(raw, "priority", int, path, f"{where}.priority", default_priority)
    _check_priority(prio, path, f"{where}.priority")
    return Point(fname, template, kind, inst, prop, match, i, min=lo, max=hi, max_rate_per_min=rate,
                 priority=prio, description=desc)


def _check_priority(prio: int, path: Path, where: str) -> None:
    lo, hi = PRIORITY_RANGE
    if not lo <= prio <= hi:
        raise ConfigError(path, where, f"must be in {lo}..{hi}, got {prio} (BACnet priorities 1-7 belong to life "
                                       "safety, critical equipment and minimum on/off; 8 is the manual operator)")


def _device(raw: Any, path: Path) -> DeviceSettings:
    if not isinstance(raw, Mapping):
        raise ConfigError(path, "device", "is required: a table with at least 'address'")
    unknown = sorted(set(raw) - _DEVICE_KEYS)
    if unknown:
        raise ConfigError(path, f"device.{unknown[0]}", f"unknown key; allowed: {sorted(_DEVICE_KEYS)}")
    address = toml_value(raw, "address", str, path, "device.address")
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(path, "device.address", f"must be 'host:port' (BACnet/IP, e.g. '192.168.1.20:47808'), "
                                                  f"got {address!r}")
    instance = toml_value(raw, "instance", int, path, "device.instance", None) if "instance" in raw else None
    if instance is not None and not 0 <= instance < 4194303:
        raise ConfigError(path, "device.instance", f"must be in 0..4194302, got {instance}")
    prio = toml_value(raw, "priority", int, path, "device.priority", 10)
    _check_priority(prio, path, "device.priority")
    local = toml_value(raw, "local_address", str, path, "device.local_address", "127.0.0.1/8:0")
    timeout = toml_value(raw, "apdu_timeout_s", float, path, "device.apdu_timeout_s", 1.0)
    if not 0.05 <= timeout <= 30.0:
        raise ConfigError(path, "device.apdu_timeout_s", f"must be in 0.05..30 s, got {timeout}")
    retries = toml_value(raw, "apdu_retries", int, path, "device.apdu_retries", 2)
    if not 0 <= retries <= 10:
        raise ConfigError(path, "device.apdu_retries", f"must be in 0..10, got {retries}")
    rpm = toml_value(raw, "read_multiple", bool, path, "device.read_multiple", True)
    return DeviceSettings(address, instance, prio, local, timeout, retries, rpm)


def load_point_map(path: str | Path, building: Building, *, address_override: str | None = None) -> PointMap:
    """Read and check a point map for ``building`` (errors: ConfigError naming file and field).

    ``address_override`` replaces ``device.address`` (the one-command demo puts its virtual
    building on a free port)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(path, "<file>", f"cannot read the point map: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<syntax>", str(exc)) from None
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise ConfigError(path, unknown[0], f"unknown key; allowed: {sorted(_TOP_KEYS)}")
    dev = _device(doc.get("device"), path)
    if address_override:
        dev = DeviceSettings(address_override, dev.instance, dev.priority, dev.local_address, dev.apdu_timeout_s,
                             dev.apdu_retries, dev.read_multiple)
    wd = doc.get("watchdog", {})
    rd = doc.get("readings", {})
    for name, table, keys in (("watchdog", wd, {"periods"}), ("readings", rd, {"max_hold_ticks"})):
        if not isinstance(table, Mapping):
            raise ConfigError(path, name, "must be a table")
        extra = sorted(set(table) - keys)
        if extra:
            raise ConfigError(path, f"{name}.{extra[0]}", f"unknown key; allowed: {sorted(keys)}")
    periods = toml_value(wd, "periods", int, path, "watchdog.periods", 2)
    if not 1 <= periods <= 100:
        raise ConfigError(path, "watchdog.periods", f"must be in 1..100 decision periods, got {periods}")
    hold = toml_value(rd, "max_hold_ticks", int, path, "readings.max_hold_ticks", 10)
    if not 0 <= hold <= 2880:
        raise ConfigError(path, "readings.max_hold_ticks", f"must be in 0..2880 ticks, got {hold}")
    raw_points = doc.get("points")
    if not isinstance(raw_points, list) or not raw_points:
        raise ConfigError(path, "points", "must be a non-empty array of tables ([[points]])")
    points = tuple(_point(r, i, path, building, dev.priority) for i, r in enumerate(raw_points))
    seen_fields: dict[str, int] = {}
    seen_objects: dict[tuple[str, int, str], int] = {}
    for p in points:
        if p.field in seen_fields:
            raise ConfigError(path, f"points[{p.index}].field", f"{p.field} is already mapped by "
                                                                f"points[{seen_fields[p.field]}]")
        seen_fields[p.field] = p.index
        key = (p.object_type, p.instance, p.prop)
        if key in seen_objects:
            raise ConfigError(path, f"points[{p.index}].object", f"{p.object_type}:{p.instance} {p.prop} is "
                                                                 f"already mapped by points[{seen_objects[key]}]")
        seen_objects[key] = p.index
    pm = PointMap(str(path), dev, points, periods, hold, building.room_ids, tuple(z.id for z in building.zones))
    _check_coverage(pm, path, building)
    return pm


def _all_or_none(pm: PointMap, path: Path, template: str, ids: tuple[str, ...], kind: str) -> bool:
    have = [i for i in ids if pm.has(template.replace(f"<{kind}>", i))]
    if have and len(have) != len(ids):
        missing = [i for i in ids if i not in have]
        raise ConfigError(path, "points", f"{template} is mapped for {', '.join(have)} but not for "
                                          f"{', '.join(missing)}: map it for every {kind} or for none")
    return bool(have)


def _check_coverage(pm: PointMap, path: Path, building: Building) -> None:
    """What the adapter needs to stand in the plant's place."""
    for r in building.room_ids:
        if not pm.has(f"rooms.{r}.t_room_c"):
            raise ConfigError(path, "points", f"rooms.{r}.t_room_c (the room-air temperature of {r}) is not "
                                              "mapped: every room needs one")
    if not pm.has("ahu.supply_temp_sp_c"):
        raise ConfigError(path, "points", "ahu.supply_temp_sp_c (the supply-air temperature set point) is not mapped")
    if not (pm.has("ahu.power_kw") or pm.has("ahu.energy_kwh")):
        raise ConfigError(path, "points", "no power meter: map ahu.power_kw or ahu.energy_kwh (the energy KPI "
                                          "comes from it)")
    per_room = _all_or_none(pm, path, "rooms.<room>.flow_sp_m3_s", building.room_ids, "room")
    per_zone = _all_or_none(pm, path, "zones.<zone>.flow_sp_m3_s", tuple(z.id for z in building.zones), "zone")
    if per_room == per_zone:
        raise ConfigError(path, "points", "map the supply-flow set points either per room "
                                          "(rooms.<room>.flow_sp_m3_s) or per zone (zones.<zone>.flow_sp_m3_s), "
                                          + ("not both" if per_room else "one of them"))
    if per_zone:
        for z in building.zones:
            if z.damper == "per-room":
                raise ConfigError(path, "points", f"zone {z.id} has per-room dampers in the building file: map "
                                                  "rooms.<room>.flow_sp_m3_s for its rooms")
    for tmpl in ("rooms.<room>.t_desk_c", "rooms.<room>.flow_m3_s", "rooms.<room>.heater_duty_sp",
                 "rooms.<room>.fan_speed_sp_m_s"):
        _all_or_none(pm, path, tmpl, building.room_ids, "room")


# ---- checks against the device (its answers are fetched by thermalsim.bms.bacnet) ----------

@dataclass(frozen=True)
class DeviceAnswer:
    """What the device said about one point's object at start-up."""

    exists: bool
    units: str | None = None                 # its 'units' property (None if it has none)
    has_priority_array: bool = False
    error: str = ""                          # the device's error for the object, if any


def device_problems(pm: PointMap, answers: Mapping[str, DeviceAnswer]) -> list[ConfigError]:
    """The point map against the device, before anything is written: an unknown object, a unit
    other than the map's, a command point without a priority array (not commandable)."""
    path = Path(pm.path)
    out: list[ConfigError] = []
    for p in pm.points:
        a = answers.get(p.field)
        where = f"points[{p.index}]"
        if a is None or not a.exists:
            why = a.error if a is not None and a.error else "unknown-object"
            out.append(ConfigError(path, f"{where}.object", f"device {pm.device.address} has no "
                                                            f"{p.object_type}:{p.instance} ({why}) for {p.field}"))
            continue
        if a.units is not None and normalise_unit(a.units) != normalise_unit(p.unit):
            out.append(ConfigError(path, f"{where}.unit", f"{p.field}: the map says {p.unit} but the device "
                                                          f"reports {a.units} for {p.object_type}:{p.instance}"))
        if p.commandable and not a.has_priority_array:
            out.append(ConfigError(path, f"{where}.object", f"{p.field}: {p.object_type}:{p.instance} has no "
                                                            "priority array: it is not commandable"))
    return out
