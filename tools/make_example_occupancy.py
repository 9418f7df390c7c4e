"""Write the SYNTHETIC example occupancy files in thermalsim/data/examples/own-occupancy/.

They are MADE FOR THE TESTS (and as templates for users' own data), not measurements: a
seeded toy model of office presence (arrival, lunch, meetings, short breaks, departure) at
1-min resolution, then observed the way three common sources report it:

* ``synthetic-presence-5min.csv`` - presence per 5-min interval (occupied if present at any
  minute of it), 3 rooms, 10 weekdays, ISO timestamps in local time;
* ``synthetic-pir-hourly.csv`` - a motion (PIR) sensor per office, reported hourly
  (occupied if it saw motion in the hour; a seated person moves in 60 % of minutes),
  4 offices, 15 weekdays, timestamps WITHOUT zero padding ("2019-04-24 0:00");
* ``synthetic-presence-15min-utc.csv`` - presence per 15-min interval, 2 rooms of a building
  in Europe/Brussels, 10 weekdays, timestamps in UTC with an explicit offset ("+00:00").

Run from the repository root: ``python tools/make_example_occupancy.py``. Deterministic.
"""
from __future__ import annotations

import datetime as dt
import zoneinfo
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "thermalsim" / "data" / "examples" / "own-occupancy"
MINUTES = 1440


def office_day(rng: np.random.Generator) -> np.ndarray:
    """(1440,) presence per minute of one toy office day (1 = present)."""
    x = np.zeros(MINUTES, dtype=np.uint8)
    if rng.random() < 0.04:                      # a day off
        return x
    arrive = int(np.clip(rng.normal(8.6, 0.55), 6.5, 11.0) * 60)
    leave = int(np.clip(rng.normal(17.3, 0.7), 14.5, 20.5) * 60)
    x[arrive:leave] = 1
    if rng.random() < 0.8:                       # lunch
        start = int(rng.normal(12.25, 0.3) * 60)
        x[start:start + int(rng.uniform(25, 60))] = 0
    for _ in range(rng.poisson(0.7)):            # meetings elsewhere
        start = int(rng.uniform(arrive + 30, max(arrive + 31, leave - 60)))
        x[start:start + int(rng.uniform(40, 100))] = 0
    for _ in range(rng.poisson(2.0)):            # short breaks
        start = int(rng.uniform(arrive, max(arrive + 1, leave - 5)))
        x[start:start + int(rng.uniform(3, 15))] = 0
    return x


def weekdays(first: dt.date, n: int) -> list[dt.date]:
    out, d = [], first
    while len(out) < n:
        if d.weekday() < 5:
            out.append(d)
        d += dt.timedelta(days=1)
    return out


def any_per_block(minutes: np.ndarray, block: int) -> np.ndarray:
    return minutes.reshape(-1, block).max(axis=1)


def write_presence_5min(rng: np.random.Generator) -> Path:
    path = OUT / "synthetic-presence-5min.csv"
    rows = ["timestamp,space_id,occupied"]
    for room in ("room-a", "room-b", "room-c"):
        for day in weekdays(dt.date(2019, 4, 29), 10):
            blocks = any_per_block(office_day(rng), 5)
            for k, v in enumerate(blocks):
                t = dt.datetime.combine(day, dt.time()) + dt.timedelta(minutes=5 * k)
                rows.append(f"{t:%Y-%m-%d %H:%M},{room},{int(v)}")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def write_pir_hourly(rng: np.random.Generator) -> Path:
    path = OUT / "synthetic-pir-hourly.csv"
    rows = ["timestamp,space_id,occupied"]
    for office in ("office-01", "office-02", "office-03", "office-04"):
        for day in weekdays(dt.date(2019, 4, 22), 15):
            present = office_day(rng)
            motion = present & (rng.random(MINUTES) < 0.6).astype(np.uint8)
            hours = any_per_block(motion, 60)
            for h, v in enumerate(hours):
                rows.append(f"{day.year}-{day.month:02d}-{day.day:02d} {h}:00,{office},{int(v)}")  # no zero padding
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def write_presence_utc(rng: np.random.Generator) -> Path:
    path = OUT / "synthetic-presence-15min-utc.csv"
    zone = zoneinfo.ZoneInfo("Europe/Brussels")
    rows = ["timestamp,space_id,occupied"]
    for room in ("room-1", "room-2"):
        for day in weekdays(dt.date(2019, 5, 6), 10):
            blocks = any_per_block(office_day(rng), 15)
            for k, v in enumerate(blocks):
                local = dt.datetime.combine(day, dt.time(), tzinfo=zone) + dt.timedelta(minutes=15 * k)
                utc = local.astimezone(dt.timezone.utc)
                rows.append(f"{utc:%Y-%m-%dT%H:%M:%S}+00:00,{room},{int(v)}")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20240613)
    for write in (write_presence_5min, write_pir_hourly, write_presence_utc):
        p = write(rng)
        print(f"wrote {p} ({p.stat().st_size / 1000:.0f} kB)")


if __name__ == "__main__":
    main()
