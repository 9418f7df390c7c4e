"""Hourly outdoor-temperature files: ECCC hourly CSV and EnergyPlus EPW readers.

Both readers return an :class:`HourlyWeather`: a regular hourly grid of naive local-standard-time
instants ``times`` and the dry-bulb temperature ``t_out_c`` observed at each instant (NaN where
the file has no value). Missing values are kept as NaN and reported, never filled; the
interpolation functions in :mod:`thermalsim.weather.interpolate` refuse windows that need them.

Alignment (docs/weather.md):

* ECCC hourly: the row ``"2016-01-01 00:00"`` is the observation at 00:00 Local Standard Time
  (LST, no daylight saving time, as the file header states); ``times`` holds that instant.
* EPW: the row (month, day, hour h = 1..24) covers the hour ENDING at h:00 and its dry-bulb
  temperature is the value at h:00 ("at the time indicated", EPW data dictionary; EnergyPlus
  interpolates within the hour from the previous row's value, which is what linear
  interpolation between our instants reproduces). ``times`` = 00:00 of (month, day) + h hours,
  so hour 24 of Dec 31 is 00:00 of January 1 of the following year. A typical-year file
  (year column varying by month, NREL TMY3) is mapped onto a nominal non-leap year
  (default 2017, whose January 1 is a Sunday like the TMY3 files' DATA PERIODS line).

References
----------
[1] ECCC Historical Climate Data, hourly data CSV format, https://climate.weather.gc.ca/
[2] EnergyPlus Auxiliary Programs, "EnergyPlus Weather File (EPW) Data Dictionary".
[3] Wilcox, S. and Marion, W., "Users Manual for TMY3 Data Sets", NREL/TP-581-43156 (2008).
"""
from __future__ import annotations

import calendar
import csv
import datetime as dt
import hashlib
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Union

import numpy as np

from thermalsim.cache import ProcessMemo

if TYPE_CHECKING:  # pragma: no cover
    from importlib.resources.abc import Traversable

__all__ = [
    "HourlyWeather", "WeatherFileError", "WeatherGapError", "load_eccc_hourly", "load_epw",
    "load_weather_file", "bundled_weather", "BUNDLED_WEATHER", "format_hour_runs",
]

WeatherSource = Union[str, "os.PathLike[str]", "Traversable"]

HOUR = np.timedelta64(3600, "s")
#: ECCC column holding the air temperature (Latin-1 degree sign).
ECCC_TEMP_COLUMN = "Temp (\u00b0C)"
ECCC_TEMP_FLAG_COLUMN = "Temp Flag"
ECCC_DATE_COLUMN = "Date/Time"
#: Number of fields of an EPW data row (EPW data dictionary: N1..N29 after the 6 date/source fields).
EPW_FIELDS = 35
EPW_HEADER_LINES = 8
EPW_DRY_BULB_INDEX = 6
#: EPW "missing" code for dry-bulb temperature: values >= 99.9 are missing [2].
EPW_DRY_BULB_MISSING = 99.9
#: Plausible range of an outdoor dry-bulb temperature [degC]; outside it the file is malformed.
PLAUSIBLE_T_OUT_C = (-70.0, 70.0)


class WeatherFileError(ValueError):
    """A weather file is malformed. The message names the file, the line and the field."""

    def __init__(self, path: str, line: int | None, field_name: str | None, reason: str):
        self.path = path
        self.line = line
        self.field_name = field_name
        self.reason = reason
        where = path
        if line is not None:
            where += f": line {line}"
        if field_name is not None:
            where += f": field {field_name!r}"
        super().__init__(f"{where}: {reason}")


class WeatherGapError(ValueError):
    """A requested window needs hourly temperatures that are missing from, or outside, the file.

    Attributes: ``source`` (file), ``missing`` (needed hours with no value, datetime64[s]),
    ``outside`` (needed hours beyond the file's first/last instant), ``window`` (first and last
    needed hour).
    """

    def __init__(self, source: str, window: tuple[np.datetime64, np.datetime64],
                 missing: np.ndarray, outside: np.ndarray, covers: tuple[np.datetime64, np.datetime64],
                 request: str):
        self.source = source
        self.window = window
        self.missing = missing
        self.outside = outside
        parts = []
        if missing.size:
            parts.append(f"missing in the file: {format_hour_runs(missing)}")
        if outside.size:
            parts.append(f"outside the file (it covers {_fmt(covers[0])} .. {_fmt(covers[1])}): "
                         f"{format_hour_runs(outside)}")
        n_needed = int((window[1] - window[0]) // HOUR) + 1
        super().__init__(
            f"{source}: {request} needs the hourly temperatures {_fmt(window[0])} .. {_fmt(window[1])} "
            f"({n_needed} hours); {'; '.join(parts)}. Gaps are never filled: choose covered days "
            f"or another weather file")


def _fmt(t: Any) -> str:
    return str(np.datetime64(t, "m")).replace("T", " ")


def format_hour_runs(hours: np.ndarray, max_runs: int = 10) -> str:
    """Compress sorted hourly instants into runs: ``"2016-07-04 00:00 .. 2016-07-31 23:00 (672 hours)"``.

    Runs are separated by ``", "``; after ``max_runs`` runs the rest is summarised.
    """
    h = np.asarray(hours, dtype="datetime64[s]")
    if h.size == 0:
        return "none"
    breaks = np.flatnonzero(np.diff(h) != HOUR) + 1
    starts = np.concatenate(([0], breaks))
    ends = np.concatenate((breaks - 1, [h.size - 1]))
    out = []
    for s, e in zip(starts[:max_runs], ends[:max_runs]):
        n = int(e - s + 1)
        if n == 1:
            out.append(f"{_fmt(h[s])} (1 hour)")
        else:
            out.append(f"{_fmt(h[s])} .. {_fmt(h[e])} ({n} hours)")
    if starts.size > max_runs:
        rest = int(np.sum(ends[max_runs:] - starts[max_runs:] + 1))
        out.append(f"and {starts.size - max_runs} more runs ({rest} hours)")
    return ", ".join(out)


@dataclass(frozen=True, eq=False)
class HourlyWeather:
    """Hourly outdoor dry-bulb temperature of one station / file.

    Attributes
    ----------
    name : station or location name (from the file)
    source_file : the file it was read from (for messages)
    source_format : ``"eccc-hourly"`` or ``"epw"``
    timezone : how the times are to be read, e.g. "Local Standard Time (UTC-05:00), no DST"
    utc_offset_h : offset of that standard time from UTC [h], None if the file does not say
    times : (n,) datetime64[s], naive local standard time, regular 1-h grid, the instant each
        temperature applies to (see the module docstring for the EPW alignment)
    t_out_c : (n,) float, dry-bulb temperature [degC], NaN where missing
    typical_year : True for a typical-year file whose real years were mapped to ``nominal_year``
    nominal_year : the year ``times`` uses for a typical-year file, else None
    """

    name: str
    source_file: str
    source_format: str
    timezone: str
    utc_offset_h: float | None
    times: np.ndarray
    t_out_c: np.ndarray
    typical_year: bool = False
    nominal_year: int | None = None
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = np.array(self.times, dtype="datetime64[s]")
        temps = np.array(self.t_out_c, dtype=float)
        if times.ndim != 1 or temps.shape != times.shape:
            raise ValueError(f"{self.source_file}: times {times.shape} and t_out_c {temps.shape} must be equal 1-D")
        if times.size == 0:
            raise ValueError(f"{self.source_file}: no hourly rows")
        if times.size > 1 and np.any(np.diff(times) != HOUR):
            raise ValueError(f"{self.source_file}: times must be a regular 1-hour grid")
        if np.any(np.isinf(temps)):
            raise ValueError(f"{self.source_file}: t_out_c must be finite or NaN")
        times.flags.writeable = False
        temps.flags.writeable = False
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "t_out_c", temps)

    def __len__(self) -> int:
        return int(self.times.size)

    @property
    def first_time(self) -> np.datetime64:
        return self.times[0]

    @property
    def last_time(self) -> np.datetime64:
        return self.times[-1]

    def missing_hours(self) -> np.ndarray:
        """Instants (datetime64[s]) inside the file's span that have no temperature."""
        return self.times[np.isnan(self.t_out_c)]

    def missing_hours_text(self) -> str:
        """The missing hours compressed into runs (``format_hour_runs``)."""
        return format_hour_runs(self.missing_hours())


# --------------------------------------------------------------------------------------------
# reading helpers

def _read_bytes(source: WeatherSource) -> tuple[bytes, str]:
    if hasattr(source, "read_bytes") and not isinstance(source, (str, os.PathLike)):
        return source.read_bytes(), str(source)  # importlib.resources Traversable
    p = Path(source)  # type: ignore[arg-type]
    try:
        return p.read_bytes(), str(p)
    except OSError as exc:
        raise WeatherFileError(str(p), None, None, f"cannot read: {exc.strerror or exc}") from exc


def _parse_float(text: str, label: str, line: int, field_name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise WeatherFileError(label, line, field_name, f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise WeatherFileError(label, line, field_name, f"{text!r} is not a finite number")
    return value


def _check_plausible(value: float, label: str, line: int, field_name: str) -> None:
    lo, hi = PLAUSIBLE_T_OUT_C
    if not lo < value < hi:
        raise WeatherFileError(label, line, field_name,
                               f"{value} degC is outside the plausible range ({lo}, {hi})")


def _regular_grid(stamps: list[dt.datetime], values: list[float], lines: list[int],
                  label: str) -> tuple[np.ndarray, np.ndarray]:
    """Place observations on a regular hourly grid; absent rows become NaN (missing hours)."""
    t = np.array(stamps, dtype="datetime64[s]")
    step = np.diff(t)
    bad = np.flatnonzero(step <= np.timedelta64(0, "s"))
    if bad.size:
        i = int(bad[0]) + 1
        raise WeatherFileError(label, lines[i], ECCC_DATE_COLUMN,
                               f"{_fmt(t[i])} is not after the previous row's {_fmt(t[i - 1])}")
    off = np.flatnonzero(step % HOUR != np.timedelta64(0, "s"))
    if off.size:
        i = int(off[0]) + 1
        raise WeatherFileError(label, lines[i], ECCC_DATE_COLUMN, f"{_fmt(t[i])} is not on the hourly grid")
    grid = np.arange(t[0], t[-1] + HOUR, HOUR)
    temps = np.full(grid.shape, np.nan)
    temps[((t - t[0]) // HOUR).astype(int)] = values
    return grid, temps


# --------------------------------------------------------------------------------------------
# ECCC

def load_eccc_hourly(path: WeatherSource, *, utc_offset_h: float | None = None,
                     name: str | None = None) -> HourlyWeather:
    """Read an Environment and Climate Change Canada hourly-data CSV [1].

    Format: Latin-1 text; key/value header lines (16 in the files ECCC serves), then a column
    header row whose first field is ``"Date/Time"``; one row per hour with ``Date/Time`` as
    ``YYYY-MM-DD HH:MM`` in Local Standard Time and the air temperature in ``Temp (°C)``.

    A row with an empty temperature (or too few fields to hold one, as in ECCC's rows for
    hours with no data) or flagged ``M`` (missing) is a missing hour (NaN); rows absent from
    the sequence are missing hours too.

    Parameters
    ----------
    path : file path or importlib.resources Traversable
    utc_offset_h : offset of the station's standard time from UTC [h], if known (the file only
        says "Local Standard Time")
    name : display name; default the file's "Station Name"

    Raises
    ------
    WeatherFileError
        no ``Date/Time`` header, no temperature column, an unparsable date or a non-numeric
        temperature (naming file, line and field), times not increasing or not on the hour.
    """
    raw, label = _read_bytes(path)
    text = raw.decode("latin-1")
    if text.startswith("\u00ef\u00bb\u00bf"):  # UTF-8 BOM seen through Latin-1
        text = text[3:]
    lines = text.splitlines()
    meta: dict[str, str] = {}
    header: list[str] | None = None
    header_line = 0
    reader = csv.reader(lines)
    for lineno, row in enumerate(reader, start=1):
        if row and row[0].lstrip("\ufeff").strip() == ECCC_DATE_COLUMN:
            header = [c.strip() for c in row]
            header_line = lineno
            break
        if len(row) >= 2:
            meta[row[0].strip()] = row[1].strip()
        elif len(row) == 1 and row[0].strip():
            meta.setdefault("notes", "")
            meta["notes"] = (meta["notes"] + " " + row[0].strip()).strip()
    if header is None:
        raise WeatherFileError(label, None, ECCC_DATE_COLUMN,
                               'no column-header row starting with "Date/Time" (ECCC hourly CSV: '
                               'header lines, then the column header)')
    # A file re-saved as UTF-8 shows the degree sign as "Â°" when read as Latin-1: accept it.
    norm = [c.replace("\u00c2\u00b0", "\u00b0") for c in header]
    if ECCC_TEMP_COLUMN not in norm:
        raise WeatherFileError(label, header_line, ECCC_TEMP_COLUMN,
                               f"temperature column missing; the header has {header}")
    ti = norm.index(ECCC_TEMP_COLUMN)
    fi = norm.index(ECCC_TEMP_FLAG_COLUMN) if ECCC_TEMP_FLAG_COLUMN in norm else None

    stamps: list[dt.datetime] = []
    values: list[float] = []
    rows_at: list[int] = []
    for lineno, row in enumerate(reader, start=header_line + 1):
        if not row or all(not c.strip() for c in row):
            continue
        stamp_text = row[0].strip()
        try:
            stamp = dt.datetime.strptime(stamp_text, "%Y-%m-%d %H:%M")
        except ValueError:
            raise WeatherFileError(label, lineno, ECCC_DATE_COLUMN,
                                   f"{stamp_text!r} is not a date-time YYYY-MM-DD HH:MM") from None
        if stamp.minute != 0:
            raise WeatherFileError(label, lineno, ECCC_DATE_COLUMN, f"{stamp_text!r} is not on the hour")
        value = math.nan
        if len(row) > ti and row[ti].strip():
            value = _parse_float(row[ti].strip(), label, lineno, ECCC_TEMP_COLUMN)
            _check_plausible(value, label, lineno, ECCC_TEMP_COLUMN)
            if fi is not None and len(row) > fi and row[fi].strip() == "M":
                value = math.nan
        stamps.append(stamp)
        values.append(value)
        rows_at.append(lineno)
    if not stamps:
        raise WeatherFileError(label, header_line, None, "no data rows after the column header")
    times, temps = _regular_grid(stamps, values, rows_at, label)

    lst = any("Local Standard Time" in v or "Local Standard Time" in k for k, v in meta.items())
    tz = "Local Standard Time (LST)" if lst else "local time as in the file (the file does not say LST)"
    if utc_offset_h is not None:
        tz += f", UTC{_offset_text(utc_offset_h)}"
    tz += ", no daylight saving time" if lst else ""
    return HourlyWeather(
        name=name or meta.get("Station Name", Path(label).stem), source_file=label,
        source_format="eccc-hourly", timezone=tz, utc_offset_h=utc_offset_h, times=times, t_out_c=temps,
        metadata={k: v for k, v in meta.items() if k in (
            "Station Name", "Province", "Latitude", "Longitude", "Elevation", "Climate Identifier",
            "WMO Identifier", "TC Identifier")},
    )


def _offset_text(h: float) -> str:
    sign = "+" if h >= 0 else "-"
    minutes = int(round(abs(h) * 60))
    return f"{sign}{minutes // 60:02d}:{minutes % 60:02d}"


# --------------------------------------------------------------------------------------------
# EPW

_EPW_DATE_FIELDS = ("year", "month", "day", "hour", "minute")


def load_epw(path: WeatherSource, *, nominal_year: int = 2017, name: str | None = None) -> HourlyWeather:
    """Read the dry-bulb temperature of an EnergyPlus Weather (EPW) file [2].

    Format: 8 header lines (LOCATION first, DATA PERIODS last), then one row of 35
    comma-separated fields per hour: year, month, day, hour (1..24, the hour ENDING at that
    time), minute, data source flags, dry-bulb temperature [degC] (index 6), ... Values >= 99.9
    are EPW's "missing" code and become NaN.

    Alignment: the temperature of row (month, day, hour h) is taken as the value at
    00:00 + h hours of that day (end of the hour), see the module docstring.

    Parameters
    ----------
    path : file path or importlib.resources Traversable
    nominal_year : year used when the year column varies (typical year, e.g. TMY3); must not be
        a leap year (a TMY has no February 29). Ignored for single-year files.
    name : display name; default "<city>, <state>, <country> (<source>)" from LOCATION

    Raises
    ------
    WeatherFileError
        a missing LOCATION / DATA PERIODS line, sub-hourly data, a row without 35 fields, an
        unparsable date field or temperature, or rows that are not consecutive hours.
    """
    if calendar.isleap(nominal_year):
        raise ValueError(f"nominal_year {nominal_year} is a leap year; a typical year has 365 days")
    raw, label = _read_bytes(path)
    lines = raw.decode("latin-1").splitlines()
    if len(lines) <= EPW_HEADER_LINES:
        raise WeatherFileError(label, len(lines), None, f"only {len(lines)} lines; an EPW file has "
                               f"{EPW_HEADER_LINES} header lines and then hourly rows")
    loc = lines[0].lstrip("\ufeff").split(",")
    if loc[0].strip().upper() != "LOCATION" or len(loc) < 10:
        raise WeatherFileError(label, 1, "LOCATION", "first line must be the LOCATION record (10 fields)")
    try:
        tz_h = float(loc[8])
    except ValueError:
        raise WeatherFileError(label, 1, "LOCATION time zone", f"{loc[8]!r} is not a number") from None
    periods = lines[EPW_HEADER_LINES - 1].split(",")
    if periods[0].strip().upper() != "DATA PERIODS":
        raise WeatherFileError(label, EPW_HEADER_LINES, "DATA PERIODS",
                               f"line {EPW_HEADER_LINES} must be the DATA PERIODS record")
    if len(periods) > 2 and periods[2].strip() not in ("", "1"):
        raise WeatherFileError(label, EPW_HEADER_LINES, "records per hour",
                               f"{periods[2].strip()} records per hour; only hourly EPW files are supported")

    rows: list[tuple[int, list[int], float]] = []
    for lineno, line in enumerate(lines[EPW_HEADER_LINES:], start=EPW_HEADER_LINES + 1):
        if not line.strip():
            continue
        f = line.split(",")
        if len(f) != EPW_FIELDS:
            raise WeatherFileError(label, lineno, None,
                                   f"has {len(f)} comma-separated fields; an EPW data row has {EPW_FIELDS}")
        date: list[int] = []
        for i, fname in enumerate(_EPW_DATE_FIELDS):
            try:
                date.append(int(f[i]))
            except ValueError:
                raise WeatherFileError(label, lineno, fname, f"{f[i]!r} is not an integer") from None
        fname = "dry-bulb temperature (field 7)"
        value = _parse_float(f[EPW_DRY_BULB_INDEX].strip(), label, lineno, fname)
        if value >= EPW_DRY_BULB_MISSING:
            value = math.nan
        else:
            _check_plausible(value, label, lineno, fname)
        rows.append((lineno, date, value))
    if not rows:
        raise WeatherFileError(label, EPW_HEADER_LINES, None, "no data rows")

    years = {r[1][0] for r in rows}
    typical = len(years) > 1
    stamps: list[dt.datetime] = []
    for lineno, (year, month, day, hour, _minute), _ in rows:
        if not 1 <= hour <= 24:
            raise WeatherFileError(label, lineno, "hour", f"{hour} is not in 1..24")
        try:
            d0 = dt.datetime(nominal_year if typical else year, month, day)
        except ValueError as exc:
            raise WeatherFileError(label, lineno, "month/day", f"{month}/{day}: {exc}") from None
        stamps.append(d0 + dt.timedelta(hours=hour))
    t = np.array(stamps, dtype="datetime64[s]")
    if t.size > 1:
        bad = np.flatnonzero(np.diff(t) != HOUR)
        if bad.size:
            i = int(bad[0]) + 1
            raise WeatherFileError(label, rows[i][0], "month/day/hour",
                                   f"{_fmt(t[i])} does not follow {_fmt(t[i - 1])} by one hour")
    if typical and t.size != 8760:
        raise WeatherFileError(label, rows[-1][0], None,
                               f"a typical-year file must have 8760 hourly rows, found {t.size}")
    city, state, country, source = (s.strip() for s in loc[1:5])
    label_name = name or ", ".join(s for s in (city, state, country) if s) + (f" ({source})" if source else "")
    return HourlyWeather(
        name=label_name, source_file=label, source_format="epw",
        timezone=f"Local Standard Time, UTC{_offset_text(tz_h)}, no daylight saving time",
        utc_offset_h=tz_h, times=t, t_out_c=np.array([r[2] for r in rows]), typical_year=typical,
        nominal_year=nominal_year if typical else None,
        metadata={"WMO": loc[5].strip(), "Latitude": loc[6].strip(), "Longitude": loc[7].strip(),
                  "Elevation": loc[9].strip(),
                  "years": ",".join(str(y) for y in sorted(years))},
    )


# --------------------------------------------------------------------------------------------
# bundled files and dispatch

@dataclass(frozen=True)
class _Bundled:
    file: str
    fmt: str
    utc_offset_h: float | None


#: Weather files shipped with ThermalSim (thermalsim/data/weather, see ATTRIBUTION.md there).
BUNDLED_WEATHER: dict[str, _Bundled] = {
    "kitchener-waterloo-2016-01": _Bundled("kitchener-waterloo-2016-01.csv", "eccc-hourly", -5.0),
    "kitchener-waterloo-2016-07": _Bundled("kitchener-waterloo-2016-07.csv", "eccc-hourly", -5.0),
    "chicago-ohare-tmy3": _Bundled("chicago-ohare-tmy3.epw", "epw", -6.0),
}


def _sniff(raw_head: bytes) -> str | None:
    head = raw_head.lstrip(b"\xef\xbb\xbf")
    if head.startswith(b"LOCATION,"):
        return "epw"
    if head.startswith(b'"Station Name"') or b'"Date/Time"' in head:
        return "eccc-hourly"
    return None


def load_weather_file(path: str | os.PathLike[str]) -> HourlyWeather:
    """Read a weather file, choosing the reader by extension (``.epw``, ``.csv``) or by content.

    Raises WeatherFileError if the format is not recognised.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".epw":
        return load_epw(p)
    if suffix == ".csv":
        return load_eccc_hourly(p)
    raw, label = _read_bytes(p)
    fmt = _sniff(raw[:4096])
    if fmt == "epw":
        return load_epw(p)
    if fmt == "eccc-hourly":
        return load_eccc_hourly(p)
    raise WeatherFileError(label, 1, None, "format not recognised: expected an EPW file (first line "
                           "LOCATION,...) or an ECCC hourly CSV (\"Station Name\" ... \"Date/Time\")")


class ParsedWeatherMemo(ProcessMemo["HourlyWeather"]):
    """Weather files this process has read, reused by later runs (a campaign worker reads the
    same file for thousands of runs; parsing it is most of the weather service's start-up).

    The key is how the file was named and read plus the SHA-256 of its bytes, read again
    for every run: a changed file is parsed again (and a bad one raises as before - only
    files that parsed are kept). An ``HourlyWeather`` is immutable (frozen, read-only
    arrays), so reusing one cannot change a result. At most ``max_entries`` are kept (least
    recently used dropped).
    """

    def __init__(self, max_entries: int = 8):
        super().__init__(max_entries)

    def get(self, how: tuple[object, ...], source: WeatherSource, parse: Callable[[], HourlyWeather]) -> HourlyWeather:
        try:
            raw, _ = _read_bytes(source)
        except WeatherFileError:
            return parse()                   # the reader names the file it cannot read
        return self.get_or_build(how + (hashlib.sha256(raw).hexdigest(),), parse)


#: the memo ``bundled_weather`` uses: one per process
_PARSED = ParsedWeatherMemo()


def bundled_weather(name: str | os.PathLike[str]) -> HourlyWeather:
    """A bundled weather data set by name, or a weather file by path.

    Names: ``"kitchener-waterloo-2016-01"``, ``"kitchener-waterloo-2016-07"`` (ECCC, LST
    UTC-05:00) and ``"chicago-ohare-tmy3"`` (NREL TMY3 EPW, UTC-06:00), read from the package
    data with importlib.resources. Anything else is treated as a file path
    (:func:`load_weather_file`). A file this process has read before with the same bytes is
    not parsed again (``ParsedWeatherMemo``).
    """
    key = str(name)
    if key in BUNDLED_WEATHER:
        b = BUNDLED_WEATHER[key]
        node = resources.files("thermalsim").joinpath("data", "weather", b.file)
        if b.fmt == "epw":
            return _PARSED.get(("bundled", key), node, lambda: load_epw(node))
        return _PARSED.get(("bundled", key), node,
                           lambda: load_eccc_hourly(node, utc_offset_h=b.utc_offset_h, name=None))
    p = Path(key)
    if p.suffix or os.sep in key or "/" in key:
        if not p.exists():
            raise WeatherFileError(key, None, None, "no such weather file (an ECCC hourly CSV or an EPW file)")
        if p.is_dir():
            raise WeatherFileError(key, None, None, "is a folder, not a weather file")
        return _PARSED.get(("file", key), p, lambda: load_weather_file(p))
    raise WeatherFileError(key, None, None,
                           f"unknown bundled weather; known: {sorted(BUNDLED_WEATHER)} (or give a file path)")
