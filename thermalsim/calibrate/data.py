"""Read a measured room series through a column mapping into per-day arrays.

Pipeline (each step logged; every refusal raises :class:`CalibrationDataError` naming the
file, the column and the 1-based file line numbers, the header being line 1):

1. read the CSV as text; the mapped columns must exist;
2. parse the timestamp column (default the first column; ``timestamp_format``, else
   ``YYYY-MM-DD HH:MM[:SS]`` with or without zero padding, see :mod:`thermalsim.timeparse`);
   timestamps with a UTC offset are converted to the building's ``timezone`` (required
   then; offsets are never dropped). Timestamps must be strictly increasing. The sampling
   step is the median timestamp step unless ``time_step_s`` declares it; a declared step
   finer than the file's is refused (most grid rows would be invented by interpolation).
   Every step must be a whole multiple of it (larger steps are missing rows and become
   gaps; anything else is an irregular timestamp and is refused);
3. convert the mapped columns to numbers (empty cells and ``nan``/``NA``/``null`` are missing;
   any other non-numeric text is refused with its line numbers) and to internal units
   (degC, kW, kW/m^2, fraction);
4. interpolate linearly over interior gaps of at most ``max_gap_s`` (per column); longer
   gaps stay missing;
5. optionally resample to ``resample_s`` by block mean (blocks aligned to midnight, labelled
   by their start; mean of the valid samples in the block);
6. cut into calendar days (of the naive timestamps). A day is simulated from its first
   complete sample (all mapped columns present) over its contiguous complete run; it is used
   only if that run covers ``min_day_coverage`` of the day, otherwise it is dropped with a
   warning that names the columns and lines of the missing values.
"""
from __future__ import annotations

import dataclasses
import difflib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from thermalsim.calibrate.errors import CalibrationDataError, format_lines
from thermalsim.calibrate.mapping import CsvMapping, to_celsius, to_fraction, to_kw, to_kw_m2
from thermalsim.timeparse import TimestampError, parse_timestamp, parse_timezone, to_local

log = logging.getLogger(__name__)

_NA_TOKENS = frozenset({"", "nan", "NaN", "NAN", "NA", "N/A", "n/a", "null", "NULL", "None", "none"})


@dataclass(frozen=True)
class CalibrationData:
    """Measured days on a regular grid, arrays of shape (n_days, n_per_day).

    t_room_c     : measured room temperature [degC] (NaN outside the day's run)
    t_out_c      : outdoor temperature [degC]
    heating_x    : exogenous heating proxy x (water-delta-t: K; power: kW; otherwise 0)
    drive_c      : drive temperature u [degC] (drive-temperature kind; otherwise 0)
    solar_kw_m2  : irradiance [kW/m^2] (0 when the solar extension is off)
    occupancy    : occupancy O [-] (1 when no occupancy column is mapped)
    start, end   : per day, first simulated sample and one past the last one
    drive        : True for the drive-temperature kind (H = g (u - T)), else H = g x
    """

    source: str
    step_s: float
    day_labels: tuple[str, ...]
    t_room_c: np.ndarray
    t_out_c: np.ndarray
    heating_x: np.ndarray
    drive_c: np.ndarray
    solar_kw_m2: np.ndarray
    occupancy: np.ndarray
    start: np.ndarray
    end: np.ndarray
    drive: bool = False
    heating_kind: str = "water-delta-t"
    heating_description: str = ""
    solar_enabled: bool = False
    has_occupancy: bool = False
    dropped: tuple[tuple[str, str], ...] = ()
    file_step_s: float = 0.0              # sampling step of the file [s] (before resampling)
    step_detected: bool = False           # file_step_s was detected from the timestamps, not declared

    @property
    def n_days(self) -> int:
        return len(self.day_labels)

    @property
    def n_per_day(self) -> int:
        return int(self.t_room_c.shape[1])

    @property
    def n_scored(self) -> int:
        """Number of scored samples (every sample of a run except its initial one)."""
        return int(np.sum(np.maximum(self.end - self.start - 1, 0)))

    def subset(self, days: Sequence[int] | np.ndarray) -> "CalibrationData":
        """The same data restricted to the days with these indices (in this order)."""
        idx = np.asarray(days, dtype=int)
        arrays = {f: getattr(self, f)[idx] for f in ("t_room_c", "t_out_c", "heating_x", "drive_c", "solar_kw_m2",
                                                      "occupancy", "start", "end")}
        return dataclasses.replace(self, day_labels=tuple(self.day_labels[i] for i in idx), **arrays)

    def score_mask(self) -> np.ndarray:
        """Boolean (n_days, n_per_day): samples that count in the RMSE (run minus its first sample)."""
        k = np.arange(self.n_per_day)[None, :]
        return (k > self.start[:, None]) & (k < self.end[:, None])

    @classmethod
    def from_arrays(
        cls, *, t_room_c: np.ndarray, t_out_c: np.ndarray, step_s: float, heating_x: np.ndarray | None = None,
        drive_c: np.ndarray | None = None, solar_kw_m2: np.ndarray | None = None, occupancy: np.ndarray | None = None,
        day_labels: Sequence[str] | None = None, source: str = "<arrays>",
    ) -> "CalibrationData":
        """Build from complete (n_days, n_per_day) arrays (synthetic data, tests).

        Give ``heating_x`` (exogenous proxy, H = g x) or ``drive_c`` (H = g (u - T)), not both.
        """
        t = np.atleast_2d(np.asarray(t_room_c, dtype=float))
        shape = t.shape
        if heating_x is not None and drive_c is not None:
            raise ValueError("give heating_x or drive_c, not both")

        def arr(a: np.ndarray | None, fill: float) -> np.ndarray:
            return np.full(shape, fill) if a is None else np.broadcast_to(np.asarray(a, dtype=float), shape).copy()

        labels = tuple(day_labels) if day_labels is not None else tuple(f"day{i:02d}" for i in range(shape[0]))
        drive = drive_c is not None
        return cls(
            source=source, step_s=float(step_s), day_labels=labels, t_room_c=t.copy(), t_out_c=arr(t_out_c, 0.0),
            heating_x=arr(heating_x, 0.0), drive_c=arr(drive_c, 0.0), solar_kw_m2=arr(solar_kw_m2, 0.0),
            occupancy=arr(occupancy, 1.0), start=np.zeros(shape[0], dtype=int), end=np.full(shape[0], shape[1]),
            drive=drive,
            heating_kind="drive-temperature" if drive else ("water-delta-t" if heating_x is not None else "none"),
            solar_enabled=solar_kw_m2 is not None, has_occupancy=occupancy is not None,
        )


# ----------------------------------------------------------------------------- reading


def _resolve_timestamp_column(df: pd.DataFrame, m: CsvMapping) -> CsvMapping:
    """The mapping with its timestamp column named: default the first column; "" = the unnamed one.

    pandas names a column with an empty header (an exported index) ``"Unnamed: <i>"``; the
    user should not have to know that.
    """
    cols = list(df.columns)
    if m.timestamp_column is None:
        col = cols[0]
        log.info("%s: timestamps from the first column %r (csv.timestamp_column not set)", m.path, col)
    elif m.timestamp_column == "" or m.timestamp_column.startswith("Unnamed: "):
        unnamed = [c for c in cols if str(c).startswith("Unnamed: ")]
        if m.timestamp_column in unnamed:
            col = m.timestamp_column
        elif m.timestamp_column == "" and unnamed:
            col = unnamed[0]
        else:
            raise CalibrationDataError(m.path, "", "csv.timestamp_column = \"\" means the column with an empty "
                                       f"header, but every column has a name: {cols}", what="field")
    else:
        return m
    return dataclasses.replace(m, timestamp_column=col)


def _read_text_table(m: CsvMapping) -> tuple[pd.DataFrame, CsvMapping]:
    p = m.path
    if not p.is_file():
        raise CalibrationDataError(p, "", "file not found" + (f" (mapping {m.source})" if m.source != "<memory>" else ""))
    try:
        df = pd.read_csv(p, dtype=str, keep_default_na=False, encoding=m.encoding, sep=m.delimiter,
                         skipinitialspace=True)
    except UnicodeDecodeError as exc:
        raise CalibrationDataError(p, "", f"cannot decode as {m.encoding} ({exc.reason} at byte {exc.start}); "
                                          "set csv.encoding in the mapping (e.g. 'latin-1')") from None
    except pd.errors.EmptyDataError:
        raise CalibrationDataError(p, "", "the file is empty (no header row)") from None
    except pd.errors.ParserError as exc:
        raise CalibrationDataError(p, "", f"malformed CSV: {exc}") from None
    if len(df) < 2:
        raise CalibrationDataError(p, "", f"only {len(df)} data row(s): too short to calibrate", lines=range(2, 2 + len(df)))
    m = _resolve_timestamp_column(df, m)
    missing = [(role, c) for role, c in m.used_columns().items() if c not in df.columns]
    if missing:
        role, col = missing[0]
        close = difflib.get_close_matches(col, list(df.columns), n=3, cutoff=0.5)
        hint = f"; did you mean {close}?" if close else f"; columns in the file: {list(df.columns)}"
        more = f" (also missing: {[c for _, c in missing[1:]]})" if len(missing) > 1 else ""
        raise CalibrationDataError(p, col, f"not found in the file (mapped as {role} in {m.source}){more}{hint}")
    return df, m


def _parse_stamps_default(raw: pd.Series, m: CsvMapping, col: str) -> pd.DatetimeIndex:
    """Timestamps in the default format (thermalsim.timeparse), converted to local time."""
    stamps: list = []
    bad: list[int] = []
    for i, text in enumerate(raw.tolist()):
        try:
            stamps.append(parse_timestamp(text))
        except TimestampError:
            bad.append(i)
            stamps.append(None)
    if bad:
        examples = ", ".join(repr(raw.iloc[i]) for i in bad[:3])
        raise CalibrationDataError(m.path, col, f"{len(bad)} unparsable timestamp(s) (expected YYYY-MM-DD HH:MM[:SS], "
                                   f"optionally with a UTC offset, or set csv.timestamp_format; e.g. {examples})",
                                   lines=np.asarray(bad) + 2)
    aware = np.array([t.tzinfo is not None for t in stamps])
    if aware.any() and not aware.all():
        odd = np.flatnonzero(aware != aware[0])
        raise CalibrationDataError(m.path, col, "some timestamps carry a UTC offset and others do not; use one "
                                   "convention throughout the file", lines=odd + 2)
    if aware.any():
        if m.timezone is None:
            raise CalibrationDataError(
                m.path, col, f"timestamps carry UTC offsets (e.g. {raw.iloc[0]!r}); set csv.timezone (or --timezone) "
                "to the building's time zone, e.g. 'Europe/Brussels' or '+01:00', so that they are converted to "
                "local time (offsets are never dropped)", lines=[2])
        zone = parse_timezone(m.timezone)
        stamps = [to_local(t, zone) for t in stamps]
        log.info("%s: timestamps with UTC offsets converted to local time %s", m.path, m.timezone)
    return pd.DatetimeIndex(stamps)


def _parse_timestamps(df: pd.DataFrame, m: CsvMapping) -> tuple[pd.DatetimeIndex, CsvMapping]:
    """Local-time index of the rows and the mapping with its sampling step resolved."""
    col = m.timestamp_column or ""
    raw = df[col].str.strip()
    if m.timestamp_format is None:
        idx = _parse_stamps_default(raw, m, col)
    else:
        try:
            ts = pd.to_datetime(raw, format=m.timestamp_format, errors="coerce")
        except (ValueError, TypeError) as exc:  # mixed time zones etc.
            raise CalibrationDataError(m.path, col, f"cannot parse timestamps: {exc}") from None
        bad = np.flatnonzero(ts.isna().to_numpy())
        if bad.size:
            examples = ", ".join(repr(raw.iloc[i]) for i in bad[:3])
            raise CalibrationDataError(m.path, col, f"{bad.size} unparsable timestamp(s) (format "
                                       f"{m.timestamp_format}; e.g. {examples})", lines=bad + 2)
        idx = pd.DatetimeIndex(ts)
        if idx.tz is not None:
            if m.timezone is None:
                raise CalibrationDataError(
                    m.path, col, "timestamps carry UTC offsets; set csv.timezone (or --timezone) to the building's "
                    "time zone so that they are converted to local time (offsets are never dropped)", lines=[2])
            idx = idx.tz_convert(parse_timezone(m.timezone)).tz_localize(None)
    secs = np.asarray(idx.values.astype("datetime64[s]").astype(np.int64))
    d = np.diff(secs)
    back = np.flatnonzero(d <= 0)
    if back.size:
        kind = "duplicate" if np.all(d[back] == 0) else "non-increasing"
        raise CalibrationDataError(m.path, col, f"timestamps must be strictly increasing; {back.size} {kind} step(s)",
                                   lines=back + 3)
    detected = int(round(float(np.median(d))))
    if m.time_step_s is None:
        if detected <= 0 or 86400 % detected:
            raise CalibrationDataError(
                m.path, col, f"the median timestamp step is {detected} s, which does not divide one day; "
                "set csv.time_step_s (--time-step-s) to the file's sampling step", what="column")
        m = dataclasses.replace(m, time_step_s=float(detected))
        log.info("%s: sampling step %d s detected (median of %d timestamp steps)", m.path, detected, d.size)
    step = int(round(float(m.time_step_s or detected)))
    if detected >= 2 * step and detected % step == 0:
        raise CalibrationDataError(
            m.path, col,
            f"time_step_s = {step} s, but the file's timestamps are {detected} s apart (median of {d.size} steps): "
            f"{detected // step - 1} of every {detected // step} grid rows would be missing and invented by "
            f"interpolation; set csv.time_step_s (--time-step-s) to {detected} or leave it out (detected)",
            what="column")
    irregular = np.flatnonzero(d % step != 0)
    if irregular.size:
        ex = ", ".join(f"{int(d[i])} s" for i in irregular[:3])
        raise CalibrationDataError(
            m.path, col,
            f"{irregular.size} step(s) are not a multiple of time_step_s = {step} s (e.g. {ex}); "
            "fix the file or set csv.time_step_s / csv.resample_s", lines=irregular + 3)
    if m.resample_s is not None and not (m.resample_s >= step and m.resample_s % step == 0):
        raise CalibrationDataError(m.source, "csv.resample_s", f"must be a multiple of the file's step ({step} s), "
                                   f"got {m.resample_s:g}", what="field")
    return idx, m


def _numeric(df: pd.DataFrame, col: str, m: CsvMapping) -> np.ndarray:
    raw = df[col].str.strip()
    na = raw.isin(_NA_TOKENS).to_numpy()
    vals = pd.to_numeric(raw.where(~na, None), errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero((~na) & ~np.isfinite(vals))
    if bad.size:
        examples = ", ".join(repr(raw.iloc[i]) for i in bad[:3])
        raise CalibrationDataError(m.path, col, f"{bad.size} non-numeric value(s) (e.g. {examples})", lines=bad + 2)
    return vals


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True in a 1-D boolean array."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _line_span(lines: np.ndarray, a: int, b: int) -> str:
    """Human description of grid rows [a, b) by their file lines (0 = row missing from the file)."""
    seg = lines[a:b]
    present = seg[seg > 0]
    if present.size == 0:
        before = lines[:a][lines[:a] > 0]
        after = lines[b:][lines[b:] > 0]
        lo = f"after line {before[-1]}" if before.size else "before the first row"
        hi = f" and before line {after[0]}" if after.size else ""
        return f"rows missing from the file {lo}{hi}"
    return f"lines {present[0]}-{present[-1]}" if present.size > 1 else f"line {present[0]}"


def _interpolate_short_gaps(v: np.ndarray, max_gap: int, name: str, lines: np.ndarray, path: Path) -> np.ndarray:
    """Linear interpolation over interior NaN runs of at most ``max_gap`` samples."""
    nan = ~np.isfinite(v)
    out = v.copy()
    filled = []
    for a, b in _runs(nan):
        if a == 0 or b == len(v) or b - a > max_gap:
            continue
        out[a:b] = np.interp(np.arange(a, b), [a - 1, b], [v[a - 1], v[b]])
        filled.append(_line_span(lines, a, b))
    if filled:
        log.info("%s: column '%s': linearly interpolated %d short gap(s): %s", path, name, len(filled),
                 "; ".join(filled[:5]) + (" ..." if len(filled) > 5 else ""))
    return out


def load_series(mapping: CsvMapping, *, min_days: int = 2) -> CalibrationData:
    """Read the mapped CSV into per-day arrays (see module docstring).

    Raises CalibrationDataError if the file is malformed or fewer than ``min_days`` days
    are usable (the message lists every dropped day with the columns and lines at fault).
    """
    m = mapping
    df, m = _read_text_table(m)
    log.info("%s: %d rows, mapping %s", m.path, len(df), m.source)
    declared = m.time_step_s is not None
    idx, m = _parse_timestamps(df, m)
    step = int(round(float(m.time_step_s or 0.0)))  # resolved (declared or detected) by _parse_timestamps
    secs = np.asarray(idx.values.astype("datetime64[s]").astype(np.int64))
    # regular grid from the first to the last timestamp; rows missing from the file become NaN
    pos = (secs - secs[0]) // step
    n_grid = int(pos[-1]) + 1
    lines = np.zeros(n_grid, dtype=int)
    lines[pos] = np.arange(len(df)) + 2
    if n_grid > len(df):
        log.warning("%s: %d timestamp(s) missing from the %d-s grid (treated as gaps)", m.path, n_grid - len(df), step)
    grid_secs = secs[0] + np.arange(n_grid, dtype=np.int64) * step

    def column(col: str) -> np.ndarray:
        v = np.full(n_grid, np.nan)
        v[pos] = _numeric(df, col, m)
        return v

    max_gap = int(m.max_gap_s // step)
    series: dict[str, np.ndarray] = {}
    t_room = to_celsius(column(m.room_temperature.column), m.room_temperature.unit)
    series[m.room_temperature.column] = t_room
    series[m.outdoor_temperature.column] = to_celsius(column(m.outdoor_temperature.column), m.outdoor_temperature.unit)
    h = m.heating
    for c in h.columns:
        v = column(c)
        series[c] = to_kw(v, h.unit) if h.kind == "power" else to_celsius(v, h.unit)
    if m.solar is not None and m.solar_enabled:
        solar = to_kw_m2(column(m.solar.column), m.solar.unit)
        neg = np.flatnonzero(solar < -1e-9)
        if neg.size:
            raise CalibrationDataError(m.path, m.solar.column, f"{neg.size} negative irradiance value(s)",
                                       lines=lines[neg][lines[neg] > 0])
        series[m.solar.column] = solar
    if m.occupancy is not None:
        o = to_fraction(column(m.occupancy.column), m.occupancy.unit)
        out = np.flatnonzero((o < 0) | (o > 1))
        if out.size:
            raise CalibrationDataError(m.path, m.occupancy.column,
                                       f"{out.size} occupancy value(s) outside [0, 1] (unit {m.occupancy.unit!r})",
                                       lines=lines[out][lines[out] > 0])
        series[m.occupancy.column] = o
    for name in list(series):
        series[name] = _interpolate_short_gaps(series[name], max_gap, name, lines, m.path)

    # resampling (block mean aligned to midnight)
    step_out = int(round(m.step_s))
    if step_out != step:
        block = grid_secs // step_out   # the epoch is midnight-aligned, so blocks are too
        uniq, inv = np.unique(block, return_inverse=True)
        for name, v in series.items():
            ok = np.isfinite(v)
            sums = np.bincount(inv, weights=np.where(ok, v, 0.0), minlength=len(uniq))
            counts = np.bincount(inv, weights=ok.astype(float), minlength=len(uniq))
            with np.errstate(invalid="ignore", divide="ignore"):
                series[name] = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        new_lines = np.zeros(len(uniq), dtype=int)
        for j in range(len(uniq)):
            seg = lines[inv == j]
            new_lines[j] = seg[seg > 0][0] if np.any(seg > 0) else 0
        lines, grid_secs = new_lines, uniq * step_out
        log.info("%s: resampled from %d s to %d s by block mean (blocks aligned to midnight, labelled by start)",
                 m.path, step, step_out)

    # cut into days
    n_per_day = 86400 // step_out
    day_no = grid_secs // 86400
    slot = (grid_secs % 86400) // step_out
    days = np.unique(day_no)
    labels_all = [str(np.datetime64(int(d) * 86400, "s").astype("datetime64[D]")) for d in days]
    names = list(series)
    cube = {n: np.full((len(days), n_per_day), np.nan) for n in names}
    line_cube = np.zeros((len(days), n_per_day), dtype=int)
    di = np.searchsorted(days, day_no)
    for n in names:
        cube[n][di, slot] = series[n]
    line_cube[di, slot] = lines
    complete = np.all([np.isfinite(cube[n]) for n in names], axis=0)
    keep: list[int] = []
    starts: list[int] = []
    ends: list[int] = []
    dropped: list[tuple[str, str]] = []
    for d in range(len(days)):
        ok = complete[d]
        if ok.any():
            s = int(np.argmax(ok))
            rest = np.flatnonzero(~ok[s:])
            e = s + int(rest[0]) if rest.size else n_per_day
        else:
            s = e = 0
        coverage = (e - s) / n_per_day
        if coverage >= m.min_day_coverage and e - s >= 2:
            keep.append(d)
            starts.append(s)
            ends.append(e)
            if coverage < 1.0:
                log.info("%s: day %s simulated over samples %d..%d only (%.0f %% of the day)", m.path,
                         labels_all[d], s, e - 1, 100 * coverage)
            continue
        problems = []
        for n in names:
            bad = ~np.isfinite(cube[n][d])
            if bad.any():
                runs = _runs(bad)
                spans = [_line_span(line_cube[d], a, b) for a, b in runs[:3]]
                problems.append(f"'{n}' missing {int(bad.sum())}/{n_per_day} samples ({'; '.join(spans)})")
        if not problems:
            problems.append(f"only {int(ok.sum())} of {n_per_day} samples in the file")
        reason = (f"complete run covers {100 * coverage:.0f} % of the day < min_day_coverage "
                  f"{100 * m.min_day_coverage:.0f} %: " + ", ".join(problems))
        dropped.append((labels_all[d], reason))
        log.warning("%s: day %s dropped: %s", m.path, labels_all[d], reason)
    if len(keep) < min_days:
        detail = "; ".join(f"{day}: {why}" for day, why in dropped) or "the file spans too few days"
        raise CalibrationDataError(
            m.path, m.room_temperature.column,
            f"only {len(keep)} usable day(s) of {len(days)}, need at least {min_days} "
            f"(leave-p-out needs p + 1 days); dropped: {detail}")
    k = np.asarray(keep, dtype=int)
    start = np.asarray(starts, dtype=int)
    end = np.asarray(ends, dtype=int)
    slots = np.arange(n_per_day)[None, :]
    inside = (slots >= start[:, None]) & (slots < end[:, None])

    def take(name: str | None, fill: float) -> np.ndarray:
        if name is None:
            return np.full((len(k), n_per_day), fill)
        return np.where(inside, cube[name][k], np.nan)

    t_room_arr = take(m.room_temperature.column, np.nan)
    if h.kind == "water-delta-t":
        heating_x = np.maximum(take(h.columns[0], 0) - take(h.columns[1], 0), 0.0)
        drive = np.zeros_like(t_room_arr)
    elif h.kind == "power":
        heating_x, drive = take(h.columns[0], 0), np.zeros_like(t_room_arr)
    elif h.kind == "drive-temperature":
        heating_x = np.zeros_like(t_room_arr)
        drive = np.mean([take(c, 0) for c in h.columns], axis=0)
    else:
        heating_x, drive = np.zeros_like(t_room_arr), np.zeros_like(t_room_arr)
    data = CalibrationData(
        source=str(m.path), step_s=float(step_out), day_labels=tuple(labels_all[i] for i in k),
        t_room_c=t_room_arr, t_out_c=take(m.outdoor_temperature.column, np.nan), heating_x=heating_x, drive_c=drive,
        solar_kw_m2=take(m.solar.column if (m.solar is not None and m.solar_enabled) else None, 0.0),
        occupancy=take(m.occupancy.column if m.occupancy is not None else None, 1.0),
        start=start, end=end, drive=h.kind == "drive-temperature", heating_kind=h.kind,
        heating_description=h.describe(), solar_enabled=bool(m.solar is not None and m.solar_enabled),
        has_occupancy=m.occupancy is not None, dropped=tuple(dropped),
        file_step_s=float(step), step_detected=not declared,
    )
    log.info("%s: %d usable day(s) %s..%s at %d s (%d dropped); heating: %s", m.path, data.n_days, data.day_labels[0],
             data.day_labels[-1], step_out, len(dropped), h.describe())
    return data


__all__ = ["CalibrationData", "load_series", "format_lines"]
