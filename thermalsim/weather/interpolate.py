"""Hourly temperatures at the simulation's ticks, and the controller's interval-mean forecast.

Tick k of a run starts at ``start + k * tick_s``; the plant uses the outdoor temperature at the
tick's start for the whole tick. Values between the hourly instants of a
:class:`~thermalsim.weather.hourly.HourlyWeather` are interpolated linearly in time.

Gap rule (docs/weather.md): the hourly instants a request needs are every hour from the hour at
or before the first instant to the hour at or after the last instant, where the last instant is
``start + (n_ticks - 1) * tick_s + extra_s``. If any of them is missing (NaN) or outside the file
the request fails with :class:`~thermalsim.weather.hourly.WeatherGapError` naming the file and
the hours; nothing is ever filled or extrapolated. A one-day run at 30 s therefore needs the 25
hourly values 00:00 .. 24:00 (the last tick, 23:59:30, interpolates towards 24:00).

Typical-year files (``weather.typical_year``) have no real year: a request whose start is in
another year is mapped onto ``weather.nominal_year`` (same month, day and time of day), e.g. a
scenario dated 2016-07-15 reads 2017-07-15 of the Chicago TMY3. A February 29 start cannot be
mapped (ValueError).
"""
from __future__ import annotations

import datetime as dt

import numpy as np

from thermalsim.weather.hourly import HOUR, HourlyWeather, WeatherGapError

__all__ = ["temperature_at_ticks", "forecast_means", "needed_hours", "as_file_time"]


def _as_datetime(start: dt.datetime | dt.date) -> dt.datetime:
    if isinstance(start, dt.datetime):
        if start.tzinfo is not None:
            raise ValueError(f"start {start} must be naive local standard time (the weather file's time), "
                             "not timezone-aware")
        return start
    if isinstance(start, dt.date):
        return dt.datetime.combine(start, dt.time())
    raise TypeError(f"start must be a datetime.datetime or datetime.date, got {type(start).__name__}")


def as_file_time(weather: HourlyWeather, start: dt.datetime | dt.date) -> np.datetime64:
    """The request start in the file's time axis [datetime64[s]] (typical years: mapped to the
    nominal year, see the module docstring)."""
    t = _as_datetime(start)
    if weather.typical_year and weather.nominal_year is not None and t.year != weather.nominal_year:
        try:
            t = t.replace(year=weather.nominal_year)
        except ValueError:
            raise ValueError(f"{weather.source_file}: {t:%Y-%m-%d} cannot be mapped onto the typical "
                             f"year's nominal year {weather.nominal_year} (no February 29)") from None
    return np.datetime64(t, "s")


def _check_int(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def needed_hours(weather: HourlyWeather, start: dt.datetime | dt.date, n_ticks: int, tick_s: int = 30,
                 *, extra_s: int = 0) -> tuple[np.datetime64, np.datetime64]:
    """First and last hourly instant [datetime64[s]] a request needs (the gap rule)."""
    n_ticks = _check_int("n_ticks", n_ticks, 1)
    tick_s = _check_int("tick_s", tick_s, 1)
    extra_s = _check_int("extra_s", extra_s, 0)
    t0 = as_file_time(weather, start)
    t_last = t0 + np.timedelta64((n_ticks - 1) * tick_s + extra_s, "s")
    first = t0 - (t0 - weather.times[0]) % HOUR
    last = t_last + (-(t_last - weather.times[0])) % HOUR
    return first, last


def _require(weather: HourlyWeather, first: np.datetime64, last: np.datetime64, request: str) -> None:
    hours = np.arange(first, last + HOUR, HOUR)
    inside = (hours >= weather.times[0]) & (hours <= weather.times[-1])
    outside = hours[~inside]
    idx = ((hours[inside] - weather.times[0]) // HOUR).astype(int)
    missing = hours[inside][np.isnan(weather.t_out_c[idx])]
    if outside.size or missing.size:
        raise WeatherGapError(weather.source_file, (first, last), missing, outside,
                              (weather.times[0], weather.times[-1]), request)


def temperature_at_ticks(weather: HourlyWeather, start: dt.datetime | dt.date, n_ticks: int,
                         tick_s: int = 30, *, extra_s: int = 0) -> np.ndarray:
    """Outdoor temperature at the start of each tick, linearly interpolated from hourly values.

    T(t_k) = T(h) + (t_k - h)/3600 s * (T(h + 1 h) - T(h)),  h = the hour at or before t_k,
    t_k = start + k * tick_s, k = 0 .. n_ticks - 1. Exact at the hourly instants.

    Parameters
    ----------
    weather : hourly data
    start : first tick's start, naive local standard time of the file (a date means 00:00)
    n_ticks : number of ticks [-]
    tick_s : tick length [s] (30 s base tick)
    extra_s : further seconds after the last tick that must also be covered [s], e.g. the
        forecast horizon a caller will ask for; only checked, not returned

    Returns
    -------
    (n_ticks,) outdoor dry-bulb temperature [degC]

    Raises
    ------
    WeatherGapError
        if an hourly value the window needs is missing or outside the file (see the gap rule).
    """
    first, last = needed_hours(weather, start, n_ticks, tick_s, extra_s=extra_s)
    t0 = as_file_time(weather, start)
    req = (f"{n_ticks} ticks of {tick_s} s from {str(t0).replace('T', ' ')}"
           + (f" plus {extra_s} s of forecast horizon" if extra_s else ""))
    _require(weather, first, last, req)
    rel_s = (t0 - weather.times[0]).astype("timedelta64[s]").astype(np.int64) + np.arange(n_ticks, dtype=np.int64) * tick_s
    i0 = rel_s // 3600
    frac = (rel_s - i0 * 3600) / 3600.0
    i1 = np.minimum(i0 + 1, weather.t_out_c.size - 1)
    lo = weather.t_out_c[i0]
    hi = np.where(frac > 0.0, weather.t_out_c[i1], lo)  # at an exact hour the next value is not needed
    return lo + frac * (hi - lo)


def forecast_means(weather: HourlyWeather, start: dt.datetime | dt.date, n_steps: int,
                   step_s: int = 600, *, tick_s: int = 30) -> np.ndarray:
    """Mean outdoor temperature over each forecast interval (the controller's perfect forecast).

    Interval j covers [start + j step_s, start + (j + 1) step_s); its value is the mean of the
    tick-interpolated temperatures at the step_s / tick_s tick starts inside it, i.e. exactly the
    mean of what the plant will see over the interval.

    Parameters
    ----------
    weather : hourly data
    start : start of the first interval (naive local standard time; a date means 00:00)
    n_steps : number of intervals [-]
    step_s : interval length [s], a multiple of tick_s (controller step, 600 s)
    tick_s : plant tick [s]

    Returns
    -------
    (n_steps,) interval-mean outdoor temperature [degC]

    Raises
    ------
    WeatherGapError
        under the same gap rule as :func:`temperature_at_ticks` for the ticks of all intervals.
    """
    n_steps = _check_int("n_steps", n_steps, 1)
    step_s = _check_int("step_s", step_s, 1)
    tick_s = _check_int("tick_s", tick_s, 1)
    if step_s % tick_s:
        raise ValueError(f"step_s ({step_s}) must be a multiple of tick_s ({tick_s})")
    per = step_s // tick_s
    values = temperature_at_ticks(weather, start, n_steps * per, tick_s)
    return values.reshape(n_steps, per).mean(axis=1)
