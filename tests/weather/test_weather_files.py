"""Weather readers, bundled files and the gap rule (docs/weather.md)."""
from __future__ import annotations

import datetime as dt
import hashlib
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from thermalsim.weather import (
    BUNDLED_WEATHER, HourlyWeather, WeatherFileError, WeatherGapError, bundled_weather, format_hour_runs,
    load_eccc_hourly, load_epw, load_weather_file, temperature_at_ticks,
)

SHARED = Path("/work/shared/data/weather")


# --------------------------------------------------------------------------------------------
# bundled data

def test_bundled_files_are_unchanged_copies():
    # the package must ship the data byte for byte (hashes also listed in ATTRIBUTION.md)
    expected = {
        "kitchener-waterloo-2016-01.csv": "a9b3b5b9c12b38bed5837a49cf50dd5117a9fcc571a3656f2ddb21d92c309e5a",
        "kitchener-waterloo-2016-07.csv": "13a90b614b6417901a5391e51a01e6c5ca27799c8a540386ee3414ffc573a199",
        "chicago-ohare-tmy3.epw": "3cc3dc0c7bcc93e7203e8d9aab657d384315f5a0c86cdede23f792d437a0309f",
    }
    folder = resources.files("thermalsim").joinpath("data", "weather")
    for name, digest in expected.items():
        assert hashlib.sha256(folder.joinpath(name).read_bytes()).hexdigest() == digest, name
    text = folder.joinpath("ATTRIBUTION.md").read_text(encoding="utf-8")
    assert "Open Government Licence" in text and "public domain" in text
    assert "Contains information licensed under the Open Government Licence" in text
    assert set(BUNDLED_WEATHER) == {"kitchener-waterloo-2016-01", "kitchener-waterloo-2016-07", "chicago-ohare-tmy3"}


def test_kitchener_january_744_hours_no_missing():
    w = bundled_weather("kitchener-waterloo-2016-01")
    assert isinstance(w, HourlyWeather)
    assert len(w) == 744
    assert w.missing_hours().size == 0
    assert w.times[0] == np.datetime64("2016-01-01T00:00") and w.times[-1] == np.datetime64("2016-01-31T23:00")
    assert w.t_out_c[0] == pytest.approx(-1.7)  # first row of the file: "2016-01-01 00:00" ... "-1.7"
    assert w.name == "KITCHENER/WATERLOO"
    assert "Local Standard Time" in w.timezone and "UTC-05:00" in w.timezone and w.utc_offset_h == -5.0
    # measured: Jan 15 hourly range -4.0 .. 3.6 degC; interpolated ticks stay inside it
    day = temperature_at_ticks(w, dt.date(2016, 1, 15), 2880)
    assert day.min() == pytest.approx(-4.0) and day.max() == pytest.approx(3.6)


def test_kitchener_july_gap_is_an_error_naming_the_hours():
    w = bundled_weather("kitchener-waterloo-2016-07")
    assert len(w) == 744 and w.missing_hours().size == 672
    assert w.missing_hours_text() == "2016-07-04 00:00 .. 2016-07-31 23:00 (672 hours)"
    with pytest.raises(WeatherGapError) as ei:
        temperature_at_ticks(w, dt.date(2016, 7, 15), 2880)
    msg = str(ei.value)
    assert "kitchener-waterloo-2016-07.csv" in msg
    assert "2016-07-15 00:00 .. 2016-07-16 00:00 (25 hours)" in msg
    assert isinstance(ei.value, ValueError)
    assert ei.value.missing.size == 25 and ei.value.outside.size == 0


def test_kitchener_july_second_works_third_needs_the_fourth():
    w = bundled_weather("kitchener-waterloo-2016-07")
    x = temperature_at_ticks(w, dt.date(2016, 7, 2), 2880)
    assert x.shape == (2880,) and np.isfinite(x).all()
    assert x[0] == pytest.approx(11.2)  # the file's 2016-07-02 00:00 observation
    # the last tick of July 3 (23:59:30) interpolates towards July 4 00:00, which is missing
    with pytest.raises(WeatherGapError, match=r"missing in the file: 2016-07-04 00:00 \(1 hour\)"):
        temperature_at_ticks(w, dt.date(2016, 7, 3), 2880)
    # ... and a forecast horizon reaching into the gap is refused too
    with pytest.raises(WeatherGapError, match="forecast horizon"):
        temperature_at_ticks(w, dt.date(2016, 7, 2), 2880, extra_s=86400)


def test_epw_loads_8760_rows_and_july_is_plausible():
    w = bundled_weather("chicago-ohare-tmy3")
    assert len(w) == 8760 and w.missing_hours().size == 0
    assert w.typical_year and w.nominal_year == 2017
    # hour 1 of Jan 1 = the hour ending 01:00 -> instant 01:00; hour 24 of Dec 31 -> next Jan 1 00:00
    assert w.times[0] == np.datetime64("2017-01-01T01:00") and w.times[-1] == np.datetime64("2018-01-01T00:00")
    assert w.t_out_c[0] == pytest.approx(-12.2) and w.t_out_c[-1] == pytest.approx(-6.1)
    assert "UTC-06:00" in w.timezone
    july = w.t_out_c[w.times.astype("datetime64[M]") == np.datetime64("2017-07")]
    assert july.size == 744
    # O'Hare July normal is about 24 degC; measured 24.13 degC (hourly values at July instants)
    assert 20.0 < july.mean() < 28.0
    assert july.mean() == pytest.approx(24.13, abs=0.01)


def test_typical_year_maps_the_request_year_onto_the_nominal_year():
    w = bundled_weather("chicago-ohare-tmy3")
    # 2016-07-15 00:00 -> 2017-07-15 00:00 = EPW row (7, 14, hour 24); read that row independently
    row = next(line for line in (resources.files("thermalsim") / "data" / "weather" / "chicago-ohare-tmy3.epw")
               .read_text(encoding="latin-1").splitlines()[8:] if line.split(",")[1:4] == ["7", "14", "24"])
    value = float(row.split(",")[6])
    assert temperature_at_ticks(w, dt.date(2016, 7, 15), 1)[0] == value
    with pytest.raises(ValueError, match="February 29"):
        temperature_at_ticks(w, dt.date(2016, 2, 29), 1)
    # 2017-01-01 00:00 precedes the first instant (01:00): outside the file
    with pytest.raises(WeatherGapError, match="outside the file"):
        temperature_at_ticks(w, dt.date(2017, 1, 1), 1)


def test_bundled_weather_accepts_a_path_and_sniffs_the_format(tmp_path):
    shutil.copy(SHARED / "kitchener-waterloo-2016-01.csv", tmp_path / "k.csv")
    shutil.copy(SHARED / "chicago-ohare-tmy3.epw", tmp_path / "c.weather")  # no telling extension
    assert len(bundled_weather(tmp_path / "k.csv")) == 744
    assert bundled_weather(str(tmp_path / "c.weather")).source_format == "epw"
    (tmp_path / "junk.dat").write_text("hello\n")
    with pytest.raises(WeatherFileError, match="format not recognised"):
        load_weather_file(tmp_path / "junk.dat")
    with pytest.raises(ValueError, match="unknown bundled weather"):
        bundled_weather("kitchener-2016")
    with pytest.raises(WeatherFileError, match="absent.csv.*no such weather file"):
        bundled_weather(tmp_path / "absent.csv")   # a ValueError naming the file, never a bare FileNotFoundError


# --------------------------------------------------------------------------------------------
# hand-made files: alignment, missing values, malformed input

def test_eccc_missing_values_and_absent_rows_are_nan(write_eccc):
    p = write_eccc([("2016-01-01 00:00", "1.0"), ("2016-01-01 01:00", ""),
                    '"2016-01-01 02:00","2016","01","01","02:00"',  # short row, as ECCC writes empty hours
                    ("2016-01-01 04:00", "5.0")])  # 03:00 absent
    w = load_eccc_hourly(p)
    assert len(w) == 5
    np.testing.assert_array_equal(np.isnan(w.t_out_c), [False, True, True, True, False])
    assert format_hour_runs(w.missing_hours()) == "2016-01-01 01:00 .. 2016-01-01 03:00 (3 hours)"
    assert w.utc_offset_h is None and "Local Standard Time" in w.timezone


def test_eccc_malformed_files_name_file_line_field(write_eccc):
    p = write_eccc([("2016-01-01 00:00", "1.0")], name="nocol.csv",
                   columns='"Date/Time","Year","Month","Day","Time","Data Quality","Dew Point Temp (\u00b0C)"')
    with pytest.raises(WeatherFileError, match=r"nocol\.csv: line 17: field 'Temp \(°C\)': temperature column missing"):
        load_eccc_hourly(p)

    p = write_eccc([("2016-01-01 00:00", "1.0"), ("2016-13-01 01:00", "2.0")], name="baddate.csv")
    with pytest.raises(WeatherFileError, match=r"baddate\.csv: line 19: field 'Date/Time': '2016-13-01 01:00'"):
        load_eccc_hourly(p)

    p = write_eccc([("2016-01-01 00:00", "1.0"), ("2016-01-01 01:00", "2.0"), ("2016-01-01 02:00", "warm")],
                   name="badtemp.csv")
    with pytest.raises(WeatherFileError, match=r"badtemp\.csv: line 20: field 'Temp \(°C\)': 'warm' is not a number"):
        load_eccc_hourly(p)

    p = write_eccc([("2016-01-01 01:00", "1.0"), ("2016-01-01 00:00", "2.0")], name="order.csv")
    with pytest.raises(WeatherFileError, match=r"order\.csv: line 19: .*not after"):
        load_eccc_hourly(p)

    p = write_eccc([("2016-01-01 00:00", "150.0")], name="hot.csv")
    with pytest.raises(WeatherFileError, match=r"hot\.csv: line 18: .*plausible"):
        load_eccc_hourly(p)

    p = write_eccc([], name="nohead.csv", columns='"When","Temp (\u00b0C)"')
    with pytest.raises(WeatherFileError, match=r"nohead\.csv: field 'Date/Time': no column-header row"):
        load_eccc_hourly(p)


def test_epw_alignment_on_hand_made_single_year_file(write_epw):
    p = write_epw([(2015, 3, 1, 1, "10.0"), (2015, 3, 1, 2, "20.0"), (2015, 3, 1, 3, "99.9")])
    w = load_epw(p)
    assert not w.typical_year and w.nominal_year is None
    np.testing.assert_array_equal(w.times, np.array(["2015-03-01T01:00", "2015-03-01T02:00", "2015-03-01T03:00"],
                                                    dtype="datetime64[s]"))
    assert np.isnan(w.t_out_c[2])  # 99.9 is EPW's missing code
    x = temperature_at_ticks(w, dt.datetime(2015, 3, 1, 1, 0), 3, tick_s=1800)
    np.testing.assert_array_equal(x, [10.0, 15.0, 20.0])
    with pytest.raises(WeatherGapError, match=r"missing in the file: 2015-03-01 03:00 \(1 hour\)"):
        temperature_at_ticks(w, dt.datetime(2015, 3, 1, 1, 0), 4, tick_s=1800)


def test_epw_malformed_files_name_file_line_field(write_epw):
    good = (2015, 3, 1, 1, "10.0")
    p = write_epw([good, (2015, 3, 1, 2, "11.0", 34)], name="short.epw")
    with pytest.raises(WeatherFileError, match=r"short\.epw: line 10: has 34 comma-separated fields; an EPW data row has 35"):
        load_epw(p)
    p = write_epw([good, (2015, 3, 1, 2, "n/a")], name="nan.epw")
    with pytest.raises(WeatherFileError, match=r"nan\.epw: line 10: field 'dry-bulb temperature \(field 7\)': 'n/a'"):
        load_epw(p)
    p = write_epw([good, (2015, 3, 1, 3, "11.0")], name="skip.epw")
    with pytest.raises(WeatherFileError, match=r"skip\.epw: line 10: field 'month/day/hour'"):
        load_epw(p)
    p = write_epw(["2015,x,1,1,0,?9," + ",".join(["0"] * 29)], name="month.epw")
    with pytest.raises(WeatherFileError, match=r"month\.epw: line 9: field 'month': 'x' is not an integer"):
        load_epw(p)
    p = write_epw([good], name="noloc.epw", header=["SITE,nowhere"] + [f"H{i}" for i in range(7)])
    with pytest.raises(WeatherFileError, match=r"noloc\.epw: line 1: field 'LOCATION'"):
        load_epw(p)
    with pytest.raises(ValueError, match="leap year"):
        load_epw(p, nominal_year=2016)


def test_a_file_read_again_with_the_same_bytes_is_not_parsed_again_and_a_changed_or_bad_one_is(write_eccc):
    """``bundled_weather`` keeps what it parsed by the file's bytes (a campaign worker reads
    one file for thousands of runs): the same bytes give the same object, a rewritten file
    (same path, same size) is parsed anew, and a file that fails keeps failing - nothing bad
    is kept."""
    from thermalsim.weather.hourly import _PARSED

    path = write_eccc([("2016-01-01 00:00", "-3.5"), ("2016-01-01 01:00", "-4.0")])
    first = bundled_weather(str(path))
    misses = _PARSED.misses
    assert bundled_weather(str(path)) is first and _PARSED.misses == misses
    again = write_eccc([("2016-01-01 00:00", "-3.5"), ("2016-01-01 01:00", "-4.5")])   # same name and size
    assert again == path and bundled_weather(str(path)).t_out_c.tolist() == [-3.5, -4.5]
    bad = write_eccc([("2016-01-01 00:00", "-3.5"), ("2016-01-01 01:00", "x.5")])
    for _ in range(2):
        with pytest.raises(WeatherFileError, match="line 19: field .Temp"):
            bundled_weather(str(bad))
    assert bundled_weather("kitchener-waterloo-2016-01") is bundled_weather("kitchener-waterloo-2016-01")
