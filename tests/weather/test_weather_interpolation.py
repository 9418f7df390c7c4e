"""Interpolation to ticks and the interval-mean forecast on hand-made data (exact values)."""
from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from thermalsim.weather import (
    WeatherGapError, forecast_means, load_eccc_hourly, needed_hours, temperature_at_ticks,
)


@pytest.fixture
def three_hours(write_eccc):
    # 00:00 -> 0.0, 01:00 -> 10.0, 02:00 -> 4.0 degC
    return load_eccc_hourly(write_eccc([("2016-01-01 00:00", "0.0"), ("2016-01-01 01:00", "10.0"),
                                        ("2016-01-01 02:00", "4.0")], name="three.csv"))


def test_interpolation_is_exact_on_hand_made_data(three_hours):
    w = three_hours
    np.testing.assert_array_equal(temperature_at_ticks(w, dt.date(2016, 1, 1), 5, tick_s=1800),
                                  [0.0, 5.0, 10.0, 7.0, 4.0])
    x = temperature_at_ticks(w, dt.date(2016, 1, 1), 240, tick_s=30)  # two hours of 30-s ticks
    k = np.arange(240)
    t = k * 30.0
    expected = np.where(t < 3600, 10.0 * t / 3600, 10.0 + (4.0 - 10.0) * (t - 3600) / 3600)
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-12)
    assert x[1] == pytest.approx(10.0 / 120)      # 00:00:30
    assert x[120] == 10.0                          # exactly on the hour: the observation itself
    # a start between hours
    y = temperature_at_ticks(w, dt.datetime(2016, 1, 1, 0, 45), 2, tick_s=1800)
    np.testing.assert_allclose(y, [7.5, 8.5], atol=1e-12)


def test_gap_rule_window_and_neighbour(three_hours):
    w = three_hours
    # the last tick at 01:59:30 needs 02:00 (inside); one more tick at 02:00 is exact; 02:00:30 needs 03:00
    assert needed_hours(w, dt.date(2016, 1, 1), 240) == (np.datetime64("2016-01-01T00:00"),
                                                          np.datetime64("2016-01-01T02:00"))
    temperature_at_ticks(w, dt.date(2016, 1, 1), 241)
    with pytest.raises(WeatherGapError) as ei:
        temperature_at_ticks(w, dt.date(2016, 1, 1), 242)
    assert "outside the file (it covers 2016-01-01 00:00 .. 2016-01-01 02:00): 2016-01-01 03:00 (1 hour)" in str(ei.value)
    assert "three.csv" in str(ei.value)
    # extra_s extends the window without changing the returned ticks
    with pytest.raises(WeatherGapError):
        temperature_at_ticks(w, dt.date(2016, 1, 1), 1, extra_s=2 * 3600 + 1)
    assert temperature_at_ticks(w, dt.date(2016, 1, 1), 1, extra_s=2 * 3600).shape == (1,)
    # before the file
    with pytest.raises(WeatherGapError, match="2015-12-31 23:00 \\(1 hour\\)"):
        temperature_at_ticks(w, dt.datetime(2015, 12, 31, 23, 30), 1)


def test_gap_inside_the_file_is_never_filled(write_eccc):
    w = load_eccc_hourly(write_eccc([("2016-01-01 00:00", "0.0"), ("2016-01-01 01:00", ""),
                                     ("2016-01-01 02:00", "4.0"), ("2016-01-01 03:00", "6.0")], name="hole.csv"))
    with pytest.raises(WeatherGapError, match=r"hole\.csv.*missing in the file: 2016-01-01 01:00 \(1 hour\)"):
        temperature_at_ticks(w, dt.date(2016, 1, 1), 10)
    # a window after the hole works
    np.testing.assert_array_equal(temperature_at_ticks(w, dt.datetime(2016, 1, 1, 2), 3, tick_s=1800), [4.0, 5.0, 6.0])


def test_forecast_means_equal_a_hand_computation(write_eccc):
    w = load_eccc_hourly(write_eccc([("2016-01-01 00:00", "0.0"), ("2016-01-01 01:00", "12.0")], name="ramp.csv"))
    # ramp 12 K/h: interval j averages the ticks at 600 j + 0, 30, ..., 570 s -> 12/3600 * (600 j + 285)
    f = forecast_means(w, dt.date(2016, 1, 1), 6)
    np.testing.assert_allclose(f, [0.95, 2.95, 4.95, 6.95, 8.95, 10.95], atol=1e-12)
    # the seventh interval would need 02:00
    with pytest.raises(WeatherGapError, match="2016-01-01 02:00"):
        forecast_means(w, dt.date(2016, 1, 1), 7)
    with pytest.raises(ValueError, match="multiple of tick_s"):
        forecast_means(w, dt.date(2016, 1, 1), 1, step_s=45)
    # the forecast is the mean of exactly what the plant sees
    ticks = temperature_at_ticks(w, dt.date(2016, 1, 1), 120)
    np.testing.assert_allclose(forecast_means(w, dt.date(2016, 1, 1), 6), ticks.reshape(6, 20).mean(axis=1))


def test_bad_requests(three_hours):
    with pytest.raises(ValueError, match="naive"):
        temperature_at_ticks(three_hours, dt.datetime(2016, 1, 1, tzinfo=dt.timezone.utc), 1)
    with pytest.raises(ValueError, match="n_ticks"):
        temperature_at_ticks(three_hours, dt.date(2016, 1, 1), 0)
    with pytest.raises(TypeError):
        temperature_at_ticks(three_hours, "2016-01-01", 1)  # type: ignore[arg-type]
