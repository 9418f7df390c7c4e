"""Column mapping: which CSV column is what, in which unit, at which time step.

A mapping is a small TOML file (or the equivalent CLI flags, see ``thermalsim calibrate -h``)::

    [csv]
    path = "buildingsysid-room.csv"        # relative to the mapping file
    encoding = "utf-8"
    delimiter = ","                         # optional (default ",")
    timestamp_column = "datetime"           # optional: default the first column ("" = the column with an
                                            # empty header, as pandas writes an index)
    timestamp_format = "%Y-%m-%d %H:%M:%S"  # optional (default: YYYY-MM-DD HH:MM[:SS], zero padding optional)
    timezone = "Europe/Copenhagen"          # optional: the building's time zone; timestamps with UTC
                                            # offsets are converted to it (required if they carry offsets)
    time_step_s = 900                       # optional: the file's sampling step [s]; default detected
                                            # (median timestamp step); a declared step finer than the
                                            # file's is refused
    resample_s = 900                        # optional calibration step [s] (block mean)
    max_gap_s = 3600                        # interior gaps up to this are interpolated
    min_day_coverage = 0.9                  # a day needs this share of samples

    [room_temperature]                      # the measured output
    column = "Aqara_room"
    unit = "degC"                           # degC | K | degF

    [outdoor_temperature]
    column = "temperature_2m (°C)"
    unit = "degC"

    [heating]                               # the heating/cooling input (one of the kinds)
    kind = "water-delta-t"                  # water-delta-t | drive-temperature | power | none
    columns = ["Aqara_supply", "Aqara_return"]
    unit = "degC"

    [solar]                                 # optional extension
    column = "global_tilted_irradiance (W/m²)"
    unit = "W/m2"                           # W/m2 | kW/m2
    enabled = true

    [occupancy]                             # optional; without it O = 1 at every sample
    column = "occupied"
    unit = "1"                              # 1 (fraction in [0, 1]) | %

    [bounds]                                # optional: box bounds of fitted parameters, [lower, upper]
    alpha_ex_kw_k = [1e-4, 5.0]             # (defaults: thermalsim.calibrate.model.DEFAULT_BOUNDS)

Heating kinds (the heat H [kW] delivered by the heating/cooling system, gain g fitted):

``water-delta-t``      H = g * max(T_supply - T_return, 0); columns = [supply, return];
                       g [kW/K] (the unknown water flow times c_w is absorbed in g).
``drive-temperature``  H = g * (u - T), u = mean of the listed temperature columns; this is
                       literally Eq. 1's term rho sigma v (u - T) with g = rho sigma v [kW/K]
                       (u = mean radiator water temperature: linearised radiator law).
``power``              H = g * P, P a measured heating (+) / cooling (-) power column (W | kW);
                       g dimensionless (share of the measured power reaching the room air).
``none``               H = 0 (free-floating room); no gain is fitted.
"""
from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Mapping

import numpy as np

from thermalsim.calibrate.errors import CalibrationDataError

HeatingKind = Literal["water-delta-t", "drive-temperature", "power", "none"]
HEATING_KINDS: tuple[str, ...] = ("water-delta-t", "drive-temperature", "power", "none")

#: Unit -> function converting the raw column to the internal unit.
TEMPERATURE_UNITS: dict[str, str] = {"degC": "degC", "C": "degC", "K": "K", "degF": "degF", "F": "degF"}
SOLAR_UNITS: tuple[str, ...] = ("W/m2", "kW/m2")
POWER_UNITS: tuple[str, ...] = ("W", "kW")
OCCUPANCY_UNITS: tuple[str, ...] = ("1", "%")

#: Bundled worked example (copied unchanged from the project's data set, see ATTRIBUTION.md).
EXAMPLE_CSV = "buildingsysid-room.csv"
EXAMPLE_MAPPING = "buildingsysid-room.mapping.toml"


def _field_error(path: object, field: str, reason: str) -> CalibrationDataError:
    """A mapping-field error (the message says "field '...'")."""
    return CalibrationDataError(str(path), field, reason, what="field")


def to_celsius(values: np.ndarray, unit: str) -> np.ndarray:
    """Convert temperatures from ``unit`` (degC | K | degF) to [degC]."""
    u = TEMPERATURE_UNITS[unit]
    if u == "degC":
        return values
    if u == "K":
        return values - 273.15
    return (values - 32.0) * (5.0 / 9.0)


def to_kw_m2(values: np.ndarray, unit: str) -> np.ndarray:
    """Irradiance from ``unit`` (W/m2 | kW/m2) to [kW/m^2]."""
    return values / 1000.0 if unit == "W/m2" else values


def to_kw(values: np.ndarray, unit: str) -> np.ndarray:
    """Power from ``unit`` (W | kW) to [kW]."""
    return values / 1000.0 if unit == "W" else values


def to_fraction(values: np.ndarray, unit: str) -> np.ndarray:
    """Occupancy from ``unit`` (1 | %) to a fraction [-]."""
    return values / 100.0 if unit == "%" else values


@dataclass(frozen=True)
class SeriesColumn:
    """One mapped CSV column and its unit."""

    column: str
    unit: str


@dataclass(frozen=True)
class HeatingMapping:
    """The heating/cooling input: its kind (see module docstring), columns and unit."""

    kind: HeatingKind
    columns: tuple[str, ...]
    unit: str

    @property
    def gain_unit(self) -> str:
        """Unit of the fitted gain g."""
        return {"water-delta-t": "kW/K", "drive-temperature": "kW/K", "power": "-", "none": "-"}[self.kind]

    def describe(self) -> str:
        """One line saying exactly how the columns become heat [kW]."""
        c = self.columns
        if self.kind == "water-delta-t":
            return f"H = g * max({c[0]} - {c[1]}, 0) [kW], g in kW/K (water flow x c_w absorbed in g)"
        if self.kind == "drive-temperature":
            u = c[0] if len(c) == 1 else "mean(" + ", ".join(c) + ")"
            return f"H = g * ({u} - T_room) [kW], g = rho sigma v of Eq. 1 in kW/K"
        if self.kind == "power":
            return f"H = g * {c[0]} [kW] (unit {self.unit}), g dimensionless"
        return "H = 0 (no heating/cooling input)"


@dataclass(frozen=True)
class CsvMapping:
    """Everything needed to read a measured room series (see module docstring)."""

    path: Path
    timestamp_column: str | None
    time_step_s: float | None
    room_temperature: SeriesColumn
    outdoor_temperature: SeriesColumn
    heating: HeatingMapping
    solar: SeriesColumn | None = None
    solar_enabled: bool = False
    occupancy: SeriesColumn | None = None
    timestamp_format: str | None = None
    encoding: str = "utf-8"
    delimiter: str = ","
    resample_s: float | None = None
    max_gap_s: float = 3600.0
    min_day_coverage: float = 0.9
    source: str = "<memory>"
    timezone: str | None = None
    bounds: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)

    @property
    def step_s(self) -> float:
        """Calibration step after resampling [s] (needs a declared or resolved time_step_s)."""
        step = self.resample_s or self.time_step_s
        if step is None:
            raise ValueError(f"{self.source}: time_step_s is not known before the file is read")
        return float(step)

    def with_solar(self, enabled: bool) -> "CsvMapping":
        """A copy with the solar extension switched on or off (needs a mapped solar column to be on)."""
        if enabled and self.solar is None:
            raise _field_error(self.source, "solar.column", "solar input requested but no solar column is mapped")
        return dataclasses.replace(self, solar_enabled=bool(enabled))

    def with_overrides(self, **changes: Any) -> "CsvMapping":
        """A validated copy with some fields replaced (used by the CLI flags)."""
        new = dataclasses.replace(self, **changes)
        _validate(new)
        return new

    def used_columns(self) -> dict[str, str]:
        """Role -> CSV column of every column this mapping reads (timestamp once resolved)."""
        out = {"timestamp": self.timestamp_column or "", "room_temperature": self.room_temperature.column,
               "outdoor_temperature": self.outdoor_temperature.column}
        for i, c in enumerate(self.heating.columns):
            out[f"heating[{i}]"] = c
        if self.solar is not None and self.solar_enabled:
            out["solar"] = self.solar.column
        if self.occupancy is not None:
            out["occupancy"] = self.occupancy.column
        return out


def _need(table: Mapping[str, Any], key: str, kind: type | tuple[type, ...], src: str, field: str,
          default: Any = ...) -> Any:
    if key not in table:
        if default is ...:
            raise _field_error(src, field, "is required but missing in the mapping")
        return default
    v = table[key]
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if isinstance(v, bool) and kind is not bool or not isinstance(v, kind):
        raise _field_error(src, field, f"must be of type {getattr(kind, '__name__', kind)}, got {v!r}")
    return v


def _series(doc: Mapping[str, Any], name: str, units: tuple[str, ...] | dict[str, str], src: str,
            default_unit: str | None = None, required: bool = True) -> SeriesColumn | None:
    t = doc.get(name)
    if t is None:
        if required:
            raise _field_error(src, name, f"a [{name}] table with 'column' and 'unit' is required")
        return None
    if not isinstance(t, Mapping):
        raise _field_error(src, name, "must be a table")
    col = _need(t, "column", str, src, f"{name}.column")
    unit = _need(t, "unit", str, src, f"{name}.unit", default_unit if default_unit is not None else ...)
    if unit not in units:
        raise _field_error(src, f"{name}.unit", f"unknown unit {unit!r}; known: {list(units)}")
    return SeriesColumn(col, unit)


def validate_bounds(bounds: Mapping[str, Any], src: str, field_prefix: str = "bounds") -> dict[str, tuple[float, float]]:
    """``{name: (lower, upper)}`` checked against the model's parameters; errors name the field."""
    from thermalsim.calibrate.model import DEFAULT_BOUNDS

    out: dict[str, tuple[float, float]] = {}
    for name, pair in bounds.items():
        where = f"{field_prefix}.{name}"
        if name not in DEFAULT_BOUNDS:
            raise _field_error(src, where, f"unknown parameter; known: {sorted(DEFAULT_BOUNDS)}")
        if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair)):
            raise _field_error(src, where, f"must be [lower, upper] (two numbers), got {pair!r}")
        lo, hi = float(pair[0]), float(pair[1])
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise _field_error(src, where, f"need finite lower < upper, got [{lo:g}, {hi:g}]")
        if lo < 0:
            raise _field_error(src, where, f"lower bound {lo:g} < 0: every parameter of the model is non-negative")
        out[name] = (lo, hi)
    return out


def _validate(m: CsvMapping) -> None:
    src = m.source
    if m.time_step_s is not None and not (m.time_step_s > 0 and 86400.0 % m.time_step_s == 0):
        raise _field_error(src, "csv.time_step_s", f"must be > 0 and divide one day (86400 s), got {m.time_step_s}")
    if m.timezone is not None:
        from thermalsim.timeparse import TimestampError, parse_timezone
        try:
            parse_timezone(m.timezone)
        except TimestampError as exc:
            raise _field_error(src, "csv.timezone", str(exc)) from None
    validate_bounds(m.bounds, src)
    if m.resample_s is not None and m.time_step_s is not None:
        if not (m.resample_s >= m.time_step_s and m.resample_s % m.time_step_s == 0 and 86400.0 % m.resample_s == 0):
            raise _field_error(
                src, "csv.resample_s",
                f"must be a multiple of time_step_s ({m.time_step_s}) that divides 86400 s, got {m.resample_s}")
    if len(m.delimiter) != 1:
        raise _field_error(src, "csv.delimiter", f"must be one character, got {m.delimiter!r}")
    if m.max_gap_s < 0:
        raise _field_error(src, "csv.max_gap_s", f"must be >= 0, got {m.max_gap_s}")
    if not 0.0 < m.min_day_coverage <= 1.0:
        raise _field_error(src, "csv.min_day_coverage", f"must be in (0, 1], got {m.min_day_coverage}")
    h = m.heating
    if h.kind not in HEATING_KINDS:
        raise _field_error(src, "heating.kind", f"unknown kind {h.kind!r}; known: {list(HEATING_KINDS)}")
    n_cols = {"water-delta-t": (2, 2), "drive-temperature": (1, 8), "power": (1, 1), "none": (0, 0)}[h.kind]
    if not n_cols[0] <= len(h.columns) <= n_cols[1]:
        need = {"water-delta-t": "exactly 2 columns [supply, return]", "drive-temperature": "1 or more temperature columns",
                "power": "exactly 1 power column", "none": "no columns"}[h.kind]
        raise _field_error(src, "heating.columns", f"kind {h.kind!r} needs {need}, got {list(h.columns)}")
    units = {"water-delta-t": TEMPERATURE_UNITS, "drive-temperature": TEMPERATURE_UNITS, "power": POWER_UNITS,
             "none": ("-", "")}[h.kind]
    if h.unit not in units:
        raise _field_error(src, "heating.unit", f"unknown unit {h.unit!r} for kind {h.kind!r}; known: {list(units)}")
    if m.solar_enabled and m.solar is None:
        raise _field_error(src, "solar.column", "solar input enabled but no solar column is mapped")


#: every key a mapping may hold, per table (a typo is an error, never silently ignored)
_KEYS: dict[str, frozenset[str]] = {
    "": frozenset({"csv", "room_temperature", "outdoor_temperature", "heating", "solar", "occupancy", "bounds"}),
    "csv": frozenset({"path", "encoding", "delimiter", "timestamp_column", "timestamp_format", "timezone",
                      "time_step_s", "resample_s", "max_gap_s", "min_day_coverage"}),
    "room_temperature": frozenset({"column", "unit"}),
    "outdoor_temperature": frozenset({"column", "unit"}),
    "occupancy": frozenset({"column", "unit"}),
    "heating": frozenset({"kind", "columns", "unit"}),
    "solar": frozenset({"column", "unit", "enabled"}),
}


def _check_keys(doc: Mapping[str, Any], src: str) -> None:
    for table, allowed in _KEYS.items():
        t = doc if table == "" else doc.get(table)
        if not isinstance(t, Mapping):
            continue
        for k in t:
            if k not in allowed:
                where = k if table == "" else f"{table}.{k}"
                raise _field_error(src, where, f"unknown key; allowed: {sorted(allowed)}")


def mapping_from_dict(doc: Mapping[str, Any], source: str | Path = "<memory>", base_dir: Path | None = None) -> CsvMapping:
    """Validate a parsed mapping document; errors name the mapping file and the field.

    ``base_dir`` resolves a relative ``csv.path`` (default: the mapping file's folder).
    """
    src = str(source)
    _check_keys(doc, src)
    csv_t = doc.get("csv")
    if not isinstance(csv_t, Mapping):
        raise _field_error(src, "csv", "a [csv] table (at least 'path') is required")
    bounds_t = doc.get("bounds", {})
    if not isinstance(bounds_t, Mapping):
        raise _field_error(src, "bounds", "must be a table of name = [lower, upper]")
    path = Path(_need(csv_t, "path", str, src, "csv.path"))
    if not path.is_absolute():
        base = base_dir if base_dir is not None else (Path(src).parent if src != "<memory>" else Path.cwd())
        path = base / path
    heat_t = doc.get("heating", {"kind": "none"})
    if not isinstance(heat_t, Mapping):
        raise _field_error(src, "heating", "must be a table")
    kind = _need(heat_t, "kind", str, src, "heating.kind")
    cols = heat_t.get("columns", [])
    if not isinstance(cols, list) or not all(isinstance(c, str) for c in cols):
        raise _field_error(src, "heating.columns", f"must be a list of column names, got {cols!r}")
    default_unit = {"power": "kW", "none": "-"}.get(kind, "degC")
    unit = _need(heat_t, "unit", str, src, "heating.unit", default_unit)
    heating = HeatingMapping(kind=kind, columns=tuple(cols), unit=unit)
    solar = _series(doc, "solar", SOLAR_UNITS, src, "W/m2", required=False)
    solar_enabled = bool(solar is not None and _need(doc["solar"], "enabled", bool, src, "solar.enabled", True))
    resample = csv_t.get("resample_s")
    m = CsvMapping(
        path=path,
        timestamp_column=_need(csv_t, "timestamp_column", str, src, "csv.timestamp_column", None),
        time_step_s=_need(csv_t, "time_step_s", float, src, "csv.time_step_s", None),
        room_temperature=_series(doc, "room_temperature", TEMPERATURE_UNITS, src),  # type: ignore[arg-type]
        outdoor_temperature=_series(doc, "outdoor_temperature", TEMPERATURE_UNITS, src),  # type: ignore[arg-type]
        heating=heating,
        solar=solar,
        solar_enabled=solar_enabled,
        occupancy=_series(doc, "occupancy", OCCUPANCY_UNITS, src, "1", required=False),
        timestamp_format=_need(csv_t, "timestamp_format", str, src, "csv.timestamp_format", None),
        encoding=_need(csv_t, "encoding", str, src, "csv.encoding", "utf-8"),
        delimiter=_need(csv_t, "delimiter", str, src, "csv.delimiter", ","),
        resample_s=None if resample is None else _need(csv_t, "resample_s", float, src, "csv.resample_s"),
        max_gap_s=_need(csv_t, "max_gap_s", float, src, "csv.max_gap_s", 3600.0),
        min_day_coverage=_need(csv_t, "min_day_coverage", float, src, "csv.min_day_coverage", 0.9),
        source=src,
        timezone=_need(csv_t, "timezone", str, src, "csv.timezone", None),
        bounds=validate_bounds(bounds_t, src),
    )
    _validate(m)
    return m


def load_mapping(path: str | Path) -> CsvMapping:
    """Read and validate a mapping TOML file (format in the module docstring)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationDataError(p, "", f"cannot read the mapping file: {exc.strerror}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationDataError(p, "", f"TOML syntax error: {exc}") from None
    return mapping_from_dict(doc, p, base_dir=p.parent)


def bundled_data_dir() -> Path:
    """Folder of the bundled thermal data (thermalsim/data/thermal)."""
    return Path(str(resources.files("thermalsim").joinpath("data", "thermal")))


def example_mapping() -> CsvMapping:
    """Mapping of the bundled worked example, buildingsysid-room.csv (see ATTRIBUTION.md)."""
    return load_mapping(bundled_data_dir() / EXAMPLE_MAPPING)
