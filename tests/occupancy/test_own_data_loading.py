"""Users' occupancy files: timestamps, time zones, the gap rule, the PIR hold time, granularity.

Every expected value is derived by hand in the test (30-s slots after local midnight).
"""
from __future__ import annotations

import datetime as dt
import zoneinfo

import numpy as np
import pytest

from thermalsim.occupancy.datasets import OccupancyDataError, load_generic_csv
from thermalsim.occupancy.setup import _reachable
from thermalsim.occupancy.strings import SAMPLES_PER_DAY, change_quantum_slots, fill_short_absences
from thermalsim.timeparse import TimestampError, parse_timestamp, parse_timezone, to_local

# ------------------------------------------------------------------------------ timestamps


@pytest.mark.parametrize("text, expected", [
    ("2019-04-24 0:00", dt.datetime(2019, 4, 24, 0, 0)),
    ("2019-4-2 7:05", dt.datetime(2019, 4, 2, 7, 5)),
    ("2019-04-24T13:45:30", dt.datetime(2019, 4, 24, 13, 45, 30)),
    ("2019/04/24 09:00", dt.datetime(2019, 4, 24, 9, 0)),
    ("2019-04-24 09:00:00.25", dt.datetime(2019, 4, 24, 9, 0, 0, 250000)),
])
def test_naive_timestamps_with_or_without_zero_padding(text, expected):
    assert parse_timestamp(text) == expected


@pytest.mark.parametrize("text, offset_h", [
    ("2019-05-06T06:30:00Z", 0), ("2019-05-06 06:30+02:00", 2), ("2019-05-06 06:30 +0200", 2),
    ("2019-05-06 06:30-05", -5), ("2019-05-06 06:30 UTC", 0),
])
def test_offsets_are_kept(text, offset_h):
    t = parse_timestamp(text)
    assert t.utcoffset() == dt.timedelta(hours=offset_h)


def test_conversion_to_the_buildings_time():
    brussels = parse_timezone("Europe/Brussels")
    assert to_local(parse_timestamp("2019-05-06T06:30:00Z"), brussels) == dt.datetime(2019, 5, 6, 8, 30)   # CEST
    assert to_local(parse_timestamp("2019-01-07T06:30:00Z"), brussels) == dt.datetime(2019, 1, 7, 7, 30)   # CET
    assert to_local(parse_timestamp("2019-05-06T06:30:00Z"), parse_timezone("+01:00")) == dt.datetime(2019, 5, 6, 7, 30)
    assert to_local(dt.datetime(2019, 5, 6, 6, 30), brussels) == dt.datetime(2019, 5, 6, 6, 30)   # naive = local
    with pytest.raises(TimestampError, match="no building time zone"):
        to_local(parse_timestamp("2019-05-06T06:30:00Z"), None)


@pytest.mark.parametrize("bad", ["24/04/2019 09:00", "2019-04-24 25:00", "yesterday", "2019-13-01 00:00"])
def test_unparsable_timestamps(bad):
    with pytest.raises(TimestampError):
        parse_timestamp(bad)


def test_time_zone_names():
    assert parse_timezone("America/Toronto") == zoneinfo.ZoneInfo("America/Toronto")
    assert parse_timezone("UTC-05:00").utcoffset(None) == dt.timedelta(hours=-5)
    with pytest.raises(TimestampError, match="unknown time zone"):
        parse_timezone("Mars/Olympus")


# ------------------------------------------------------------------------------ loading


def _write(tmp_path, rows, header="timestamp,space_id,occupied"):
    p = tmp_path / "occ.csv"
    p.write_text("\n".join([header] + rows) + "\n")
    return p


def _hourly_rows(day="2019-04-24", occupied_hours=range(9, 17), space="o1", pad=False):
    return [f"{day} {h:02d}:00,{space},{int(h in occupied_hours)}" if pad else f"{day} {h}:00,{space},{int(h in occupied_hours)}"
            for h in range(24)]


def test_hourly_file_loads_without_options_and_each_reading_covers_its_hour(tmp_path):
    (day,) = load_generic_csv(_write(tmp_path, _hourly_rows()))
    assert day.sampling_period_s == 3600 and day.observed_fraction == 1.0
    expected = np.zeros(SAMPLES_PER_DAY, dtype=np.uint8)
    expected[9 * 120:17 * 120] = 1                       # 09:00-17:00, 120 slots of 30 s per hour
    np.testing.assert_array_equal(day.bits, expected)


def test_a_missing_hourly_reading_is_a_one_hour_gap(tmp_path):
    rows = _hourly_rows()
    del rows[12]                                          # no 12:00 reading
    (day,) = load_generic_csv(_write(tmp_path, rows), partial_days=True)
    assert day.gaps == ((12 * 3600, 13 * 3600),)         # 11:00 holds one period (to 12:00); 13:00 starts again
    assert day.observed_fraction == pytest.approx(23 / 24)


def test_explicit_gap_rule_shorter_than_the_sampling_is_refused(tmp_path):
    with pytest.raises(OccupancyDataError, match=r"sampled every 3600 s but max_gap_s = 600 s.*occupancy.max_gap_s"):
        load_generic_csv(_write(tmp_path, _hourly_rows()), max_gap_s=600)


def test_fifteen_minute_file_with_utc_offsets_is_converted(tmp_path):
    # local Brussels (CEST) 08:00-12:00 occupied on 2019-05-06, written in UTC
    zone = zoneinfo.ZoneInfo("Europe/Brussels")
    rows = []
    for k in range(96):
        local = dt.datetime(2019, 5, 6, tzinfo=zone) + dt.timedelta(minutes=15 * k)
        occ = int(8 <= local.hour < 12)
        rows.append(f"{local.astimezone(dt.timezone.utc):%Y-%m-%dT%H:%M:%S}Z,r,{occ}")
    path = _write(tmp_path, rows)
    with pytest.raises(OccupancyDataError, match="occ.csv:2: .*UTC offset.*occupancy.timezone"):
        load_generic_csv(path)
    (day,) = load_generic_csv(path, timezone=parse_timezone("Europe/Brussels"))
    assert day.date == dt.date(2019, 5, 6) and day.sampling_period_s == 900
    assert np.flatnonzero(day.bits)[[0, -1]].tolist() == [8 * 120, 12 * 120 - 1]


def test_mixed_offsets_and_naive_timestamps_are_refused(tmp_path):
    path = _write(tmp_path, ["2019-05-06 08:00+02:00,r,1", "2019-05-06 08:05,r,1"])
    with pytest.raises(OccupancyDataError, match="occ.csv:3: .*no UTC offset, unlike the earlier rows"):
        load_generic_csv(path, timezone=parse_timezone("+02:00"))


def test_fall_back_day_in_a_dst_zone_says_what_to_do(tmp_path):
    # 2019-10-27 03:00 CEST -> 02:00 CET: UTC 00:30 and 01:30 are both 02:30 local
    path = _write(tmp_path, ["2019-10-27T00:30:00Z,r,0", "2019-10-27T01:00:00Z,r,0", "2019-10-27T01:30:00Z,r,0"])
    with pytest.raises(OccupancyDataError, match="daylight saving ends.*fixed offset"):
        load_generic_csv(path, timezone=parse_timezone("Europe/Brussels"))
    load_generic_csv(path, timezone=parse_timezone("+01:00"), partial_days=True)   # standard time: fine


def test_byte_order_mark_is_not_part_of_the_header(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes("\ufefftimestamp,space_id,occupied\n".encode("utf-8") +
                  "\n".join(_hourly_rows()).encode("utf-8") + b"\n")
    assert len(load_generic_csv(p)) == 1


# ------------------------------------------------------------------------------ hold time


def test_hold_time_fills_only_short_interior_absences():
    x = np.zeros(60, dtype=np.uint8)
    x[10:20] = 1
    x[22:30] = 1          # absence 20..21: 2 slots = 60 s
    x[40:50] = 1          # absence 30..39: 10 slots = 300 s
    held = fill_short_absences(x, 120.0)                 # hold 2 min: < 4 slots filled
    assert held[20:22].tolist() == [1, 1] and held[30:40].sum() == 0
    assert held[:10].sum() == 0 and held[50:].sum() == 0          # arrival and departure unchanged
    np.testing.assert_array_equal(fill_short_absences(x, 301.0)[10:50], np.ones(40))
    np.testing.assert_array_equal(fill_short_absences(x, 0.0), x)


def test_hold_time_never_fills_across_a_gap():
    x = np.array([1, 0, 0, 1, 0, 0, 1], dtype=np.uint8)
    observed = np.array([1, 1, 1, 1, 0, 1, 1], dtype=bool)
    held = fill_short_absences(x, 300.0, observed=observed)
    assert held.tolist() == [1, 1, 1, 1, 0, 0, 1]


def test_hold_time_in_the_loader(tmp_path):
    # 1-min PIR readings: motion 09:00-09:09, stillness 09:10-09:14 (5 min), motion 09:15-09:19
    rows = []
    for m in range(24 * 60):
        occ = int((540 <= m < 550) or (555 <= m < 560))
        rows.append(f"2019-04-24 {m // 60}:{m % 60:02d},desk,{occ}")
    path = _write(tmp_path, rows)
    (raw,) = load_generic_csv(path)
    (held,) = load_generic_csv(path, hold_time_s=600)
    assert raw.bits[1100:1110].sum() == 0                # 09:10-09:15 = slots 1100..1109
    assert held.bits[1080:1120].all() and held.bits.sum() == 40


# ------------------------------------------------------------------------------ granularity


def test_change_quantum_of_hourly_and_30s_strings():
    hourly = np.zeros((2, SAMPLES_PER_DAY), dtype=np.uint8)
    hourly[0, 9 * 120:17 * 120] = 1
    hourly[1, 8 * 120:18 * 120] = 1
    assert change_quantum_slots(hourly) == 120           # every change on an hour boundary
    hourly[1, 8 * 120 + 30:8 * 120 + 40] = 0             # a change at 08:15
    assert change_quantum_slots(hourly) == 10            # gcd(960, 990, 1000, ...) = 10 slots (5 min)


@pytest.mark.parametrize("level, reachable", [(5, True), (10, False), (15, False), (20, True)])
def test_hourly_steps_make_10_and_15_percent_unreachable_at_1pp(level, reachable):
    # steps of 1/24 = 4.1667 %: 4.17 (|d| 0.83), 8.33/12.50 (1.67/2.50), 12.50/16.67 (2.50/1.67), 20.83 (0.83)
    assert _reachable(level, 100 / 24, 1.0) is reachable
    assert _reachable(10, 100 / 24, 2.0) is True         # 8.33 is within 2 pp of 10
