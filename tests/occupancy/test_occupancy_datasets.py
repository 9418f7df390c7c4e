"""Loaders: shipped real data and malformed files."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from thermalsim.occupancy.datasets import (
    OccupancyDataError,
    load_arup,
    load_generic_csv,
    load_uci,
)
from thermalsim.occupancy.pool import select_days


def test_uci_days_and_fractions():
    days = load_uci()
    assert [d.date for d in days] == [
        dt.date(2015, 2, 3), *[dt.date(2015, 2, k) for k in range(5, 10)],
        *[dt.date(2015, 2, k) for k in range(12, 18)],
    ]
    assert all(d.observed_fraction == 1.0 and not d.generated for d in days)
    weekdays = [d for d in days if d.is_weekday]
    assert len(weekdays) == 8
    # Office room: occupied on weekdays 0.15..0.45 of 24 h (about 4-10 h), empty weekends.
    assert all(0.15 < d.occupied_fraction < 0.45 for d in weekdays)
    assert all(d.occupied_fraction == 0 for d in days if not d.is_weekday)
    # 2015-02-03 comes from datatest.txt only: 599 of its 1440 one-minute rows have
    # Occupancy=1 (counted with grep/awk), so 599/1440 = 0.4160 of the 30-s slots up to
    # the 59/61-s jitter of the timestamps (a slot or two).
    feb3 = days[0]
    assert feb3.source == "uci-occupancy-detection/datatest.txt"
    assert abs(feb3.occupied_fraction - 599 / 1440) < 3 / 2880


def test_uci_partial_days_report_gaps():
    days = load_uci(partial_days=True)
    assert len(days) == 17
    feb4 = next(d for d in days if d.date == dt.date(2015, 2, 4))
    # datatest.txt ends 10:43, datatraining.txt starts 17:51 (+1 min hold of last reading)
    assert feb4.gaps == ((10 * 3600 + 44 * 60, 17 * 3600 + 51 * 60),)
    assert "datatest.txt" in feb4.source and "datatraining.txt" in feb4.source
    sel = select_days(days)
    reasons = dict((d.date, r) for d, r in sel.excluded)
    assert "observed fraction" in reasons[dt.date(2015, 2, 4)]
    assert reasons[dt.date(2015, 2, 7)].startswith("weekend")
    assert len(sel.kept) == 8


def test_arup_days_and_fractions():
    days = load_arup()
    assert len(days) == 25  # Feb 2017 minus 15th, 20th, 25th (gaps > 10 min)
    assert all(d.space_id == "arup-desk/d1motion" for d in days)
    weekdays = [d for d in days if d.is_weekday]
    assert len(weekdays) == 18
    # PIR motion: occupied 5-30 % of the day on weekdays; weekends empty.
    assert all(0.05 < d.occupied_fraction < 0.30 for d in weekdays)
    assert all(d.occupied_fraction == 0 for d in days if not d.is_weekday)
    partial = {d.date: d for d in load_arup(partial_days=True) if d.observed_fraction < 1}
    assert sorted(partial) == [dt.date(2017, 2, 15), dt.date(2017, 2, 20), dt.date(2017, 2, 25)]
    assert partial[dt.date(2017, 2, 15)].gaps == ((10 * 3600 + 57 * 60, 11 * 3600 + 37 * 60),)


GOOD = "timestamp,space_id,occupied\n2024-03-04 00:00:00,r1,0\n2024-03-04 00:01:00,r1,1\n"


def write(tmp_path, text: str, name: str = "occ.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_generic_good_file(tmp_path):
    rows = ["timestamp,space_id,occupied"]
    for m in range(1440):
        rows.append(f"2024-03-04T{m // 60:02d}:{m % 60:02d}:00,r1,{int(540 <= m < 1020)}")
        rows.append(f"2024-03-04T{m // 60:02d}:{m % 60:02d}:00,r2,0")
    days = load_generic_csv(write(tmp_path, "\n".join(rows) + "\n"))
    assert [(d.space_id, d.date) for d in days] == [("r1", dt.date(2024, 3, 4)), ("r2", dt.date(2024, 3, 4))]
    assert np.flatnonzero(days[0].bits)[[0, -1]].tolist() == [1080, 2039]  # 09:00 .. 16:59:30
    assert days[1].occupied_fraction == 0.0


@pytest.mark.parametrize(
    "text,line,reason",
    [
        ("time,space_id,occupied\n2024-03-04 00:00,r1,0\n", 1, "missing column 'timestamp'"),
        ("timestamp,space_id\n2024-03-04 00:00,r1\n", 1, "missing column 'occupied'"),
        (GOOD + "2024-03-04 00:00:30,r1,1\n", 4, "not after the previous reading"),
        (GOOD + "2024-03-04 00:01:00,r1,1\n", 4, "not after the previous reading"),
        (GOOD + "2024-03-04 00:02:00,r1,2\n", 4, "'2' in column 'occupied' is not 0 or 1"),
        (GOOD + "2024-03-04 00:02:00,r1,nan\n", 4, "NaN in column 'occupied'"),
        (GOOD + "2024-03-04 00:02:00,r1,\n", 4, "empty value in column 'occupied'"),
        (GOOD + "04/03/2024 00:02,r1,1\n", 4, "unparsable timestamp"),
        (GOOD + "2024-03-04 00:02:00+01:00,r1,1\n", 4, "UTC offset"),
    ],
)
def test_generic_bad_files(tmp_path, text: str, line: int, reason: str):
    p = write(tmp_path, text)
    with pytest.raises(OccupancyDataError) as info:
        load_generic_csv(p)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.path == str(p) and err.line == line and reason in err.reason
    assert str(err).startswith(f"{p}:{line}: ")


def test_monotonic_is_per_space(tmp_path):
    text = GOOD + "2024-03-04 00:00:00,r2,1\n2024-03-04 00:00:30,r1,1\n"
    with pytest.raises(OccupancyDataError) as info:
        load_generic_csv(write(tmp_path, text))
    assert info.value.line == 5 and "'r1'" in info.value.reason


def test_uci_and_arup_bad_files(tmp_path):
    header = '"date","Temperature","Humidity","Light","CO2","HumidityRatio","Occupancy"\n'
    ok = '"1","2015-02-04 17:51:00",23.18,27.272,426,721.25,0.0047,1\n'
    p = write(tmp_path, header + ok + '"2","2015-02-04 17:50:00",23.1,27.2,426,721,0.0047,0\n', "u.txt")
    with pytest.raises(OccupancyDataError, match=r"u\.txt:3: .*not after"):
        load_uci([p])
    p = write(tmp_path, header + ok + '"2","2015-02-04 17:52:00",23.1,27.2,426,721,0.0047,NA\n', "v.txt")
    with pytest.raises(OccupancyDataError, match=r"v\.txt:3: .*'NA' in column 'Occupancy' is not a number"):
        load_uci([p])
    p = write(tmp_path, header.replace(',"Occupancy"', "") + ok, "w.txt")
    with pytest.raises(OccupancyDataError, match=r"w\.txt:1: missing column 'Occupancy'"):
        load_uci([p])
    arup = "time,name,time,value,dayofweek,hour,Occupancy_State\n"
    p = write(tmp_path, arup + "2017-02-01 00:00:00,d1,2017-02-01 00:00:00,0.5,2,0,0\n", "a.csv")
    with pytest.raises(OccupancyDataError, match=r"a\.csv:2: .*'0\.5' in column 'value' is not 0 or 1"):
        load_arup(p)


@pytest.mark.parametrize("text", [
    "2017-02-01 00:00:00", "2017-02-01 23:59:59", "2016-02-29 12:30:05", "1969-12-31 23:59:59",
    " 2015-02-02 14:19:00 ", "2017-02-01 00:00", "2017-2-1 0:00:00", "2017/02/01 00:00:00",
    "2017-02-01T00:00:00", "2017-02-01 00:00:00.5", "2017-02-01 ٠١:00:00",   # other digits: full parse
])
def test_clock_fast_path_reads_as_the_full_parse(text: str):
    """The 'YYYY-MM-DD HH:MM:SS' fast path of _Clock.seconds gives the full parse's seconds."""
    from thermalsim.occupancy.datasets import _EPOCH, _Clock
    from thermalsim.timeparse import parse_timestamp, to_local

    want = (to_local(parse_timestamp(text.strip()), None) - _EPOCH).total_seconds()
    clock = _Clock(None)
    assert clock.seconds(text, "f.csv", 2) == want
    assert clock.seconds(text, "f.csv", 3) == want      # the date's midnight now kept
    assert clock.aware is False


@pytest.mark.parametrize("text, reason", [
    ("2017-02-30 00:00:00", "day is out of range"),
    ("2017-13-01 00:00:00", "month must be in 1..12"),
    ("2017-02-01 24:00:00", "hour must be in 0..23"),
    ("2017-02-01 00:60:00", "minute must be in 0..59"),
    ("2017-02-01 00:00:60", "second must be in 0..59"),
    ("2017-02-01 0a:00:00", "unparsable timestamp"),
])
def test_clock_fast_path_leaves_bad_stamps_to_the_full_parse(text: str, reason: str):
    from thermalsim.occupancy.datasets import _Clock

    clock = _Clock(None)
    clock.seconds("2017-02-01 00:00:00", "f.csv", 2)      # the date's midnight kept
    with pytest.raises(OccupancyDataError, match=reason) as err:
        clock.seconds(text, "f.csv", 7)
    assert err.value.line == 7


def test_clock_fast_path_keeps_the_one_convention_rule():
    from thermalsim.occupancy.datasets import _Clock

    zone = dt.timezone(dt.timedelta(hours=1))
    clock = _Clock(zone)
    clock.seconds("2017-02-01 00:00:00+01:00", "f.csv", 2)
    with pytest.raises(OccupancyDataError, match="has no UTC offset"):
        clock.seconds("2017-02-01 00:00:30", "f.csv", 3)
    clock = _Clock(zone)
    clock.seconds("2017-02-01 00:00:00", "f.csv", 2)
    with pytest.raises(OccupancyDataError, match="has a UTC offset"):
        clock.seconds("2017-02-01 00:00:30+01:00", "f.csv", 3)
