"""Realistic MPC inputs from the bundled data: outdoor temperature and occupancy, 10-min grid.

* Winter outdoor temperature: Kitchener-Waterloo, January 2016 (Environment Canada hourly CSV,
  Latin-1, 16 header lines, column 'Temp (°C)'); hourly values linearly interpolated to 10 min.
* Summer outdoor temperature: Chicago O'Hare TMY3 EPW, July (dry-bulb = field 6); EPW hour h
  (the hour ending at h:00) is taken as the value at (h-1):00.
* Occupancy: UCI occupancy-detection data set (one office, ~1-min samples, Feb 2015), reduced to
  10 min by "occupied if any sample occupied" (DESIGN.md §4). The data has one room, so each
  simulated room is a different complete weekday of it (stated in docs/mpc.md).

Until thermalsim/data/weather is populated these read /work/shared/data (override ``root``).
"""
from __future__ import annotations

import csv
import datetime as dt
from pathlib import Path

import numpy as np

SHARED_DATA = Path("/work/shared/data")
WEEKDAYS = ("2015-02-03", "2015-02-05", "2015-02-06", "2015-02-09", "2015-02-12", "2015-02-13", "2015-02-16",
            "2015-02-17")
WEEKEND = ("2015-02-07", "2015-02-08", "2015-02-14", "2015-02-15")
STEPS_PER_DAY = 144


def _interp_hourly(hourly: np.ndarray, n_steps: int) -> np.ndarray:
    t_h = np.arange(n_steps) / 6.0
    return np.interp(t_h, np.arange(hourly.size), hourly)


def winter_outdoor_c(day: int, n_days: int = 2, root: Path = SHARED_DATA) -> np.ndarray:
    """10-min outdoor temperature [degC] from January ``day`` 00:00, Kitchener-Waterloo 2016."""
    path = root / "weather" / "kitchener-waterloo-2016-01.csv"
    with path.open(encoding="latin-1") as fh:
        lines = fh.readlines()[16:]
    rows = list(csv.DictReader(lines))
    vals = []
    for r in rows:
        x = r.get("Temp (°C)", "")
        vals.append(float(x) if x not in ("", None) else np.nan)
    v = np.asarray(vals)
    ok = np.isfinite(v)
    v = np.interp(np.arange(v.size), np.flatnonzero(ok), v[ok])
    start = (day - 1) * 24
    hourly = v[start:start + 24 * n_days + 1]
    if hourly.size < 24 * n_days + 1:
        hourly = np.concatenate([hourly, np.repeat(hourly[-1:], 24 * n_days + 1 - hourly.size)])
    return _interp_hourly(hourly, STEPS_PER_DAY * n_days)


def summer_outdoor_c(day: int, n_days: int = 2, root: Path = SHARED_DATA) -> np.ndarray:
    """10-min outdoor temperature [degC] from July ``day`` 00:00, Chicago O'Hare TMY3."""
    path = root / "weather" / "chicago-ohare-tmy3.epw"
    with path.open(encoding="latin-1") as fh:
        rows = [ln.split(",") for ln in fh.readlines()[8:]]
    temps = [float(r[6]) for r in rows if int(r[1]) == 7]
    v = np.asarray(temps)
    start = (day - 1) * 24
    hourly = v[start:start + 24 * n_days + 1]
    if hourly.size < 24 * n_days + 1:
        hourly = np.concatenate([hourly, np.repeat(hourly[-1:], 24 * n_days + 1 - hourly.size)])
    return _interp_hourly(hourly, STEPS_PER_DAY * n_days)


def occupancy_days_10min(dates: tuple[str, ...] | list[str], root: Path = SHARED_DATA) -> np.ndarray:
    """(len(dates), 144) 0/1: a date's UCI occupancy, 10-min "occupied if any minute occupied"."""
    folder = root / "occupancy" / "uci-occupancy-detection"
    stamps: dict[str, list[tuple[int, int]]] = {}
    for name in ("datatraining.txt", "datatest.txt", "datatest2.txt"):
        with (folder / name).open(encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            i_date = header.index("date") + 1      # rows carry a leading row number
            i_occ = header.index("Occupancy") + 1
            for r in reader:
                t = dt.datetime.fromisoformat(r[i_date])
                stamps.setdefault(t.date().isoformat(), []).append((t.hour * 60 + t.minute, int(r[i_occ])))
    out = np.zeros((len(dates), STEPS_PER_DAY), dtype=int)
    for i, d in enumerate(dates):
        if d not in stamps:
            raise ValueError(f"no UCI occupancy samples on {d}")
        for minute, o in stamps[d]:
            if o:
                out[i, minute // 10] = 1
    return out


def building_occupancy(n_rooms: int, day_offset: int = 0, n_days: int = 2, empty: bool = False,
                       root: Path = SHARED_DATA) -> np.ndarray:
    """(n_rooms, 144 n_days) 10-min occupancy: room j on day d is UCI weekday (j + d + offset) mod 8."""
    if empty:
        return np.zeros((n_rooms, STEPS_PER_DAY * n_days), dtype=int)
    days = occupancy_days_10min(WEEKDAYS, root)
    rows = []
    for j in range(n_rooms):
        rows.append(np.concatenate([days[(j + d + day_offset) % len(WEEKDAYS)] for d in range(n_days)]))
    return np.asarray(rows, dtype=int)
