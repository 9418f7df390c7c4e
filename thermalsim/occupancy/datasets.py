"""Loaders for real occupancy data, with validation that names file, line and reason.

Three formats are read into :class:`~thermalsim.occupancy.strings.OccupancyDay` lists:

* :func:`load_uci` — UCI "Occupancy Detection" (Candanedo & Feldheim 2016): one office
  room in Mons (Belgium), ~1-min samples, ground truth from time-stamped pictures.
* :func:`load_arup` — Arup desk PIR sensor (arupiot/smarter_environments), 1-min samples.
  The raw PIR reading ``value`` is used; ``Occupancy_State`` is ignored because it is a
  model's inference from that reading, not an observation.
* :func:`load_generic_csv` — the format for users' own data (below).

Default paths are the package-data copies under ``thermalsim/data/occupancy`` (see
``ATTRIBUTION.md`` there for licences).

Generic CSV format
------------------
A header row, then one row per reading, comma separated, UTF-8 (a byte-order mark is
accepted)::

    timestamp,space_id,occupied
    2024-03-04T08:00:00,room-101,0
    2024-03-04T08:05:00,room-101,1

* ``timestamp``: ``YYYY-MM-DD HH:MM[:SS[.ffffff]]`` (``T`` or space separator; hours, days
  and months with or without zero padding, so ``2019-04-24 0:00`` is accepted). Without a
  UTC offset it is local wall-clock time. With one (``Z``, ``+01:00``) it is an instant and
  is **converted** to the building's local time ``timezone`` (an IANA name or a fixed
  offset; see :mod:`thermalsim.timeparse`); offsets without a ``timezone`` are refused;
* ``space_id``: non-empty text; several spaces may share a file;
* ``occupied``: ``0`` or ``1`` (``0.0``/``1.0`` accepted);
* readings regularly sampled at any period (30 s, 1 min, 5 min, 15 min, 1 h, ...), strictly
  increasing in time per space (rows of different spaces may interleave). A reading covers
  the interval from its timestamp to the next reading. Extra columns are ignored. Event
  logs (a row only at each change of state) are not this format: resample them to regular
  samples first.

The gap rule: a reading holds until the next one if they are at most ``max_gap_s`` apart;
by default (``max_gap_s=None``) that is max(600 s, the space's sampling period), so hourly
data load without options and a missing hourly reading is a one-hour gap. An explicit
``max_gap_s`` shorter than the sampling period is refused.

Motion sensors: ``hold_time_s`` applies the usual PIR hold - an absence shorter than the
hold, between two occupied readings, counts as occupied
(:func:`~thermalsim.occupancy.strings.fill_short_absences`).

Local days with a daylight-saving change are not special-cased: time is taken as wall
clock, so a spring-forward day has an hour of gap and a fall-back day fails the
monotonic-time check (read the file in local standard time with a fixed-offset
``timezone`` instead).

Every loader raises :class:`OccupancyDataError` on a binary or non-UTF-8 file, a missing
column, an unparsable timestamp, a UTC offset without a time zone, time that does not
strictly increase (per space), or an occupancy value that is not 0 or 1 (including empty
and NaN).

Days and pools
--------------
Loaders keep every calendar day, weekends included (an all-zero weekend is a legitimate
string). By default they return only *whole* days — every 30-s slot covered after
bridging gaps up to ``max_gap_s`` — and with ``partial_days=True`` also the others,
with their gaps. What enters an error-matrix pool is decided by
:func:`thermalsim.occupancy.pool.select_days` (weekdays only, holidays, minimum occupied
and observed fractions), which gives a reason for every day it leaves out.
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Union

import numpy as np

try:  # Python >= 3.11
    from importlib.resources.abc import Traversable
except ImportError:  # pragma: no cover - Python 3.10
    from importlib.abc import Traversable

from thermalsim.occupancy.strings import (
    DEFAULT_MAX_GAP_S,
    SAMPLES_PER_DAY,
    TICK_S,
    OccupancyDay,
    fill_short_absences,
    gap_ranges,
    resample_to_slots,
)
from thermalsim.timeparse import TimestampError, parse_timestamp, to_local

__all__ = [
    "OccupancyDataError",
    "PathLike",
    "UCI_FILES",
    "ARUP_FILE",
    "data_path",
    "load_uci",
    "load_arup",
    "load_generic_csv",
    "sampling_period_s",
]

PathLike = Union[str, os.PathLike, Traversable]
"""A file system path or an ``importlib.resources`` Traversable."""

UCI_FILES: tuple[str, ...] = ("datatest.txt", "datatraining.txt", "datatest2.txt")
"""UCI Occupancy Detection files shipped in ``data/occupancy/uci-occupancy-detection``."""

ARUP_FILE: str = "occupancy_train_d1motion.csv"
"""Arup desk PIR file shipped in ``data/occupancy/arup-desk``."""

_EPOCH = _dt.datetime(1970, 1, 1)
_DAY_S = 86_400


class OccupancyDataError(ValueError):
    """An occupancy data file is malformed.

    The message is ``"<file>:<line>: <reason>"``; the parts are also attributes.

    Attributes
    ----------
    path : str
        The file.
    line : int
        1-based line number (the header is line 1; 0 if the file is empty).
    reason : str
        What is wrong.
    """

    def __init__(self, path: str, line: int, reason: str) -> None:
        self.path = path
        self.line = line
        self.reason = reason
        super().__init__(f"{path}:{line}: {reason}")


def data_path(*parts: str) -> Traversable:
    """Path of a file shipped in ``thermalsim/data/occupancy``.

    Parameters
    ----------
    *parts : str
        Path components below ``data/occupancy``, e.g.
        ``("uci-occupancy-detection", "datatest.txt")``.
    """
    node = resources.files("thermalsim").joinpath("data", "occupancy")
    for part in parts:
        node = node.joinpath(part)
    return node


# ---------------------------------------------------------------------------- parsing


@dataclass
class _Series:
    """Readings of one space from one or more files, in time order."""

    times_s: list[float]
    values: list[int]
    file_idx: list[int]
    last_line: int = 0
    last_file: int = -1


def _label(path: PathLike) -> str:
    return str(path)


def _source_label(path: PathLike, dataset_dir: str | None) -> str:
    """Short name recorded in OccupancyDay.source, e.g. 'uci-occupancy-detection/x.txt'."""
    name = Path(str(path)).name if not isinstance(path, Traversable) else path.name
    return f"{dataset_dir}/{name}" if dataset_dir else name


def _open_text(path: PathLike):
    # utf-8-sig: a spreadsheet's byte-order mark must not become part of the first header
    if isinstance(path, (str, os.PathLike)):
        return open(path, "r", encoding="utf-8-sig", newline="")
    return path.open("r", encoding="utf-8-sig", newline="")  # type: ignore[call-overload]  # Traversable.open takes open()'s keywords


def _read_head(path: PathLike, n: int = 4096) -> bytes:
    if isinstance(path, (str, os.PathLike)):
        with open(path, "rb") as fh:
            return fh.read(n)
    with path.open("rb") as fh:
        return fh.read(n)


@dataclass
class _Clock:
    """How the timestamps of one file become local time (and whether they carry offsets)."""

    zone: _dt.tzinfo | None
    aware: bool | None = None   # None until the first timestamp
    #: seconds of local midnight per date text ('YYYY-MM-DD') seen by the fast path
    midnights: dict[str, float] = field(default_factory=dict)

    def seconds(self, text: str, path: str, line: int) -> float:
        """Seconds since 1970-01-01 00:00 local time of one timestamp."""
        s = text.strip()
        # the bundled files' form 'YYYY-MM-DD HH:MM:SS' without offset, as the full parse below
        # would read it: midnight of the date (parsed once per date) plus the time of day; any
        # other text, an out-of-range field or a file with offsets takes the full parse
        if (len(s) == 19 and self.aware is not True and s[10] == " " and s[13] == ":" and s[16] == ":"
                and s.isascii()):
            hh, mm, ss = s[11:13], s[14:16], s[17:19]
            if hh.isdigit() and mm.isdigit() and ss.isdigit():
                h, m, sec = int(hh), int(mm), int(ss)
                if h < 24 and m < 60 and sec < 60:
                    base = self.midnights.get(s[:10])
                    if base is None:
                        base = self._midnight(s[:10])
                    if base is not None:
                        self.aware = False
                        return base + (h * 3600 + m * 60 + sec)
        if not s:
            raise OccupancyDataError(path, line, "empty timestamp")
        try:
            stamp = parse_timestamp(s)
        except TimestampError as exc:
            raise OccupancyDataError(path, line, str(exc)) from None
        aware = stamp.tzinfo is not None
        if self.aware is None:
            self.aware = aware
        elif aware != self.aware:
            raise OccupancyDataError(
                path, line,
                f"timestamp {s!r} {'has a' if aware else 'has no'} UTC offset, unlike the earlier rows; "
                "use one convention throughout the file")
        if aware and self.zone is None:
            raise OccupancyDataError(
                path, line,
                f"timestamp {s!r} carries a UTC offset but no building time zone is given; set the time zone "
                "(scenario key occupancy.timezone, e.g. 'Europe/Brussels' or '+01:00') so that readings are "
                "converted to local time (offsets are never dropped)")
        local = to_local(stamp, self.zone)
        return (local - _EPOCH).total_seconds()

    def _midnight(self, date: str) -> float | None:
        """Seconds of 00:00 local time of a 'YYYY-MM-DD' date (kept), None if it is not one."""
        y, mo, d = date[:4], date[5:7], date[8:10]
        if not (date[4] == "-" and date[7] == "-" and y.isdigit() and mo.isdigit() and d.isdigit()):
            return None
        try:
            day = _dt.datetime(int(y), int(mo), int(d))
        except ValueError:
            return None                      # the full parse names what is wrong
        value = self.midnights[date] = (day - _EPOCH).total_seconds()
        return value


#: the texts of an occupied flag as the bundled files write them, and their value
_OCCUPIED_TEXT = {"0": 0, "1": 1, "0.0": 0, "1.0": 1}


def _parse_occupied(text: str, column: str, path: str, line: int) -> int:
    known = _OCCUPIED_TEXT.get(text)
    if known is not None:
        return known
    s = text.strip()
    if not s:
        raise OccupancyDataError(path, line, f"empty value in column {column!r} (must be 0 or 1)")
    try:
        x = float(s)
    except ValueError:
        raise OccupancyDataError(
            path, line, f"value {text!r} in column {column!r} is not a number (must be 0 or 1)"
        ) from None
    if math.isnan(x):
        raise OccupancyDataError(path, line, f"NaN in column {column!r} (must be 0 or 1)")
    if x not in (0.0, 1.0):
        raise OccupancyDataError(
            path, line, f"value {text!r} in column {column!r} is not 0 or 1"
        )
    return int(x)


def _header_index(header: list[str], name: str, path: str) -> int:
    cleaned = [h.strip() for h in header]
    if name not in cleaned:
        raise OccupancyDataError(
            path, 1, f"missing column {name!r} (columns found: {', '.join(cleaned) or 'none'})"
        )
    return cleaned.index(name)  # first occurrence (the Arup file has two 'time' columns)


def _read_rows(
    path: PathLike,
    *,
    time_col: str,
    value_col: str,
    space_col: str | None,
    default_space: str,
    row_number_column: bool,
    file_idx: int,
    series: dict[str, _Series],
    timezone: _dt.tzinfo | None = None,
) -> None:
    """Parse one CSV file into ``series`` (per space), validating every row."""
    label = _label(path)
    try:
        head = _read_head(path)
    except FileNotFoundError:
        raise OccupancyDataError(label, 0, "file not found") from None
    except IsADirectoryError:
        raise OccupancyDataError(label, 0, "is a folder, not a CSV file") from None
    except OSError as exc:
        raise OccupancyDataError(label, 0, f"cannot read: {exc.strerror or exc}") from None
    if b"\x00" in head:
        raise OccupancyDataError(
            label, 1 + head[: head.index(b"\x00")].count(b"\n"),
            "binary data (NUL bytes), not a CSV text file; occupancy files are UTF-8 CSV "
            "(timestamp,space_id,occupied; docs/occupancy.md)")
    clock = _Clock(timezone)
    fh = _open_text(path)
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise OccupancyDataError(label, 0, "empty file (no header row)") from None
        except csv.Error as exc:
            raise OccupancyDataError(label, 1, f"CSV error: {exc}") from None
        except UnicodeDecodeError:
            raise _decode_error(path, label) from None
        it = _header_index(header, time_col, label)
        iv = _header_index(header, value_col, label)
        isp = _header_index(header, space_col, label) if space_col else None
        n_head = len(header)
        try:
            for row in reader:
                line = reader.line_num
                if not row or not "".join(row).strip():   # every cell blank
                    continue  # blank line
                if row_number_column and len(row) == n_head + 1:
                    row = row[1:]  # R write.table style: unnamed leading row number
                if len(row) < n_head:
                    raise OccupancyDataError(
                        label, line, f"expected {n_head} fields, found {len(row)}"
                    )
                t = clock.seconds(row[it], label, line)
                v = _parse_occupied(row[iv], value_col, label, line)
                if isp is not None:
                    space = row[isp].strip()
                    if not space:
                        raise OccupancyDataError(label, line, f"empty {space_col!r}")
                else:
                    space = default_space
                s = series.get(space)
                if s is None:
                    s = series[space] = _Series([], [], [])
                if s.times_s and t <= s.times_s[-1]:
                    prev = _EPOCH + _dt.timedelta(seconds=s.times_s[-1])
                    where = (
                        f"line {s.last_line}" if s.last_file == file_idx
                        else "the previous file's last reading"
                    )
                    hint = ""
                    if clock.aware and timezone is not None and not isinstance(timezone, _dt.timezone):
                        hint = ("; local time repeats when daylight saving ends: give the time zone as a "
                                "fixed offset (e.g. '+01:00', local standard time) instead")
                    raise OccupancyDataError(
                        label, line,
                        f"time {row[it].strip()!r} is not after the previous reading "
                        f"{prev.isoformat(sep=' ')} ({where}) for space {space!r}; "
                        f"time must strictly increase{hint}",
                    )
                s.times_s.append(t)
                s.values.append(v)
                s.file_idx.append(file_idx)
                s.last_line = line
                s.last_file = file_idx
        except csv.Error as exc:
            raise OccupancyDataError(label, reader.line_num, f"CSV error: {exc}") from None
        except UnicodeDecodeError:
            raise _decode_error(path, label) from None


def _decode_error(path: PathLike, label: str) -> OccupancyDataError:
    """Name the line and byte of the first byte that is not UTF-8 (the text reader decodes in
    blocks, so its own position says little)."""
    raw = _read_head(path, n=-1)
    try:
        raw.decode("utf-8")
        start, bad = len(raw), "?"  # pragma: no cover - the reader failed, so decoding fails too
    except UnicodeDecodeError as exc:
        start, bad = exc.start, raw[exc.start:exc.start + 1].hex()
    line = raw[:start].count(b"\n") + 1
    return OccupancyDataError(
        label, line,
        f"not UTF-8 text (byte 0x{bad} at offset {start} cannot be decoded); occupancy files are UTF-8 CSV "
        "(timestamp,space_id,occupied; docs/occupancy.md): re-save the file as UTF-8 CSV")


def sampling_period_s(times_s: np.ndarray) -> float:
    """Nominal sampling period of one space's readings [s]: the median interval (30 s if one reading)."""
    t = np.asarray(times_s, dtype=np.float64)
    return float(np.median(np.diff(t))) if t.size > 1 else float(TICK_S)


def _series_to_days(
    space: str,
    series: _Series,
    sources: Sequence[str],
    *,
    max_gap_s: float | None,
    partial_days: bool,
    hold_time_s: float = 0.0,
    label: str = "",
) -> list[OccupancyDay]:
    """Resample one space's readings onto 30-s slots, apply the hold time, cut into days."""
    t = np.asarray(series.times_s, dtype=np.float64)
    v = np.asarray(series.values, dtype=np.uint8)
    f = np.asarray(series.file_idx, dtype=np.int64)
    if t.size == 0:
        return []
    period = sampling_period_s(t)
    gap = max(DEFAULT_MAX_GAP_S, period) if max_gap_s is None else float(max_gap_s)
    if period > gap:
        raise OccupancyDataError(
            label or sources[0], 0,
            f"space {space!r} is sampled every {period:g} s but max_gap_s = {gap:g} s: every interval "
            f"would be a gap; set max_gap_s (scenario key occupancy.max_gap_s) to at least {period:g} s, "
            "or leave it unset (default: max(600 s, the sampling period))")
    first_day_s = math.floor(t[0] / _DAY_S) * _DAY_S
    n_days = int(math.floor(t[-1] / _DAY_S) - first_day_s / _DAY_S) + 1
    bits, observed = resample_to_slots(
        t - first_day_s, v, n_days * SAMPLES_PER_DAY, max_gap_s=gap, nominal_period_s=period
    )
    if hold_time_s > 0:
        bits = fill_short_absences(bits, hold_time_s, observed=observed)
    bits = bits.reshape(n_days, SAMPLES_PER_DAY)
    observed = observed.reshape(n_days, SAMPLES_PER_DAY)
    day_of_reading = ((t - first_day_s) // _DAY_S).astype(np.int64)
    day0 = (_EPOCH + _dt.timedelta(seconds=first_day_s)).date()
    days: list[OccupancyDay] = []
    for d in range(n_days):
        frac = float(observed[d].mean())
        if frac == 0.0 or (frac < 1.0 and not partial_days):
            continue
        used = np.unique(f[day_of_reading == d])
        if used.size == 0:  # covered only by a reading held over midnight
            used = np.unique(f[day_of_reading == d - 1])[-1:]
        days.append(
            OccupancyDay(
                space_id=space,
                date=day0 + _dt.timedelta(days=d),
                bits=bits[d],
                source="+".join(sources[i] for i in used),
                generated=False,
                observed_fraction=frac,
                gaps=gap_ranges(observed[d]) if frac < 1.0 else (),
                sampling_period_s=period,
            )
        )
    return days


def _as_list(paths: PathLike | Iterable[PathLike]) -> list[PathLike]:
    if isinstance(paths, (str, os.PathLike, Traversable)):
        return [paths]
    return list(paths)


# ---------------------------------------------------------------------------- loaders


def load_uci(
    paths: PathLike | Iterable[PathLike] | None = None,
    *,
    max_gap_s: float | None = None,
    partial_days: bool = False,
    hold_time_s: float = 0.0,
) -> list[OccupancyDay]:
    """Load the UCI Occupancy Detection data set as 30-s occupancy strings.

    Parameters
    ----------
    paths : path or iterable of paths, optional
        UCI files (``datatest.txt``, ``datatraining.txt``, ``datatest2.txt``). All are
        the same room and are merged in the order given; they must not overlap in
        time. Default: the three shipped copies, in time order.
    max_gap_s : float, optional
        Gaps between readings up to this length are bridged by holding [s]; default
        max(600 s, sampling period).
    partial_days : bool
        Also return days not fully covered (with ``gaps``); default whole days only.
    hold_time_s : float
        Absences shorter than this count as occupied [s] (0: none).

    Returns
    -------
    list of OccupancyDay
        One per calendar day, space ``"uci-occupancy-detection"``. With the shipped
        files: 12 whole days, 2015-02-03 and 2015-02-05..09 and 2015-02-12..17, of which
        8 are weekdays (plus 5 partial days with ``partial_days=True``).

    Notes
    -----
    Columns ``"date","Temperature","Humidity","Light","CO2","HumidityRatio",
    "Occupancy"``; each data row starts with an extra, quoted row number that has no
    header (R ``write.table`` style), which is dropped. Only ``date`` and ``Occupancy``
    are used. Samples are ~1 min apart (59–61 s), so each reading fills two 30-s slots.

    Data: L. M. Candanedo, V. Feldheim, "Accurate occupancy detection of an office room
    from light, temperature, humidity and CO2 measurements using statistical learning
    models", Energy and Buildings 112 (2016) 28–39, doi:10.1016/j.enbuild.2015.11.071;
    UCI Machine Learning Repository dataset 357, CC BY 4.0.
    """
    if paths is None:
        files: list[PathLike] = [data_path("uci-occupancy-detection", n) for n in UCI_FILES]
    else:
        files = _as_list(paths)
    series: dict[str, _Series] = {}
    for i, p in enumerate(files):
        _read_rows(
            p, time_col="date", value_col="Occupancy", space_col=None,
            default_space="uci-occupancy-detection", row_number_column=True,
            file_idx=i, series=series,
        )
    sources = [_source_label(p, "uci-occupancy-detection") for p in files]
    out: list[OccupancyDay] = []
    for space, s in series.items():
        out += _series_to_days(space, s, sources, max_gap_s=max_gap_s, partial_days=partial_days,
                               hold_time_s=hold_time_s)
    return out


def load_arup(
    path: PathLike | None = None,
    *,
    max_gap_s: float | None = None,
    partial_days: bool = False,
    hold_time_s: float = 0.0,
) -> list[OccupancyDay]:
    """Load the Arup desk PIR file as 30-s occupancy strings.

    Parameters
    ----------
    path : path, optional
        CSV with columns ``time,name,time,value,dayofweek,hour,Occupancy_State``.
        Default: the shipped ``occupancy_train_d1motion.csv``.
    max_gap_s : float, optional
        Gaps between readings up to this length are bridged by holding [s]; default
        max(600 s, sampling period).
    partial_days : bool
        Also return days not fully covered (with ``gaps``); default whole days only.
    hold_time_s : float
        PIR hold: absences shorter than this count as occupied [s] (0: the raw motion
        signal; the default pool uses 1200 s, docs/occupancy.md).

    Returns
    -------
    list of OccupancyDay
        One per calendar day, space ``"arup-desk/<name>"``. With the shipped file
        (2017-02-01..28): 25 whole days, 18 of them weekdays; 2017-02-15 (41-min gap),
        2017-02-20 (24-min gap) and 2017-02-25 (7.6-h gap) are partial.

    Notes
    -----
    Occupancy is the raw PIR reading ``value`` (0/1 per minute). ``Occupancy_State``
    is *not* used: it is a model's inference from the PIR signal, not ground truth.
    The first of the two ``time`` columns is used. A PIR sensor reports motion, not
    presence: a seated occupant often produces minutes without motion, so these strings
    have many short "absences" and a lower occupied fraction than true presence.

    Data: arupiot/smarter_environments, MIT licence.
    """
    file = data_path("arup-desk", ARUP_FILE) if path is None else path
    series: dict[str, _Series] = {}
    _read_rows(
        file, time_col="time", value_col="value", space_col="name",
        default_space="", row_number_column=False, file_idx=0, series=series,
    )
    sources = [_source_label(file, "arup-desk")]
    out: list[OccupancyDay] = []
    for name, s in series.items():
        out += _series_to_days(
            f"arup-desk/{name}", s, sources, max_gap_s=max_gap_s, partial_days=partial_days,
            hold_time_s=hold_time_s,
        )
    return out


def load_generic_csv(
    path: PathLike,
    *,
    max_gap_s: float | None = None,
    partial_days: bool = False,
    timestamp_column: str = "timestamp",
    space_column: str = "space_id",
    occupied_column: str = "occupied",
    timezone: _dt.tzinfo | None = None,
    hold_time_s: float = 0.0,
) -> list[OccupancyDay]:
    """Load a CSV in the generic ThermalSim occupancy format (module docstring).

    Parameters
    ----------
    path : path
        The CSV file.
    max_gap_s : float, optional
        Gaps between readings up to this length are bridged by holding [s]; must be at
        least the sampling period. Default max(600 s, each space's sampling period).
    partial_days : bool
        Also return days not fully covered (with ``gaps``); default whole days only.
    timestamp_column, space_column, occupied_column : str
        Column names, if the file uses others.
    timezone : datetime.tzinfo, optional
        The building's time zone (:func:`thermalsim.timeparse.parse_timezone`); required
        if the timestamps carry UTC offsets, which are converted to it.
    hold_time_s : float
        Motion-sensor hold: absences shorter than this count as occupied [s] (0: none).

    Returns
    -------
    list of OccupancyDay
        Per space (in order of first appearance), one per calendar day.
    """
    series: dict[str, _Series] = {}
    _read_rows(
        path, time_col=timestamp_column, value_col=occupied_column, space_col=space_column,
        default_space="", row_number_column=False, file_idx=0, series=series, timezone=timezone,
    )
    sources = [_source_label(path, None)]
    out: list[OccupancyDay] = []
    for space, s in series.items():
        out += _series_to_days(space, s, sources, max_gap_s=max_gap_s, partial_days=partial_days,
                               hold_time_s=hold_time_s, label=_label(path))
    return out
