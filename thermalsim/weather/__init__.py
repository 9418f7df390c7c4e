"""Outdoor weather: hourly file readers (ECCC CSV, EPW), bundled data sets, interpolation to
the 30-s ticks and interval-mean forecasts, with a strict gap rule (docs/weather.md)."""
from thermalsim.weather.hourly import (
    BUNDLED_WEATHER, HourlyWeather, WeatherFileError, WeatherGapError, bundled_weather, format_hour_runs,
    load_eccc_hourly, load_epw, load_weather_file,
)
from thermalsim.weather.interpolate import as_file_time, forecast_means, needed_hours, temperature_at_ticks

__all__ = [
    "BUNDLED_WEATHER", "HourlyWeather", "WeatherFileError", "WeatherGapError", "bundled_weather",
    "format_hour_runs", "load_eccc_hourly", "load_epw", "load_weather_file",
    "as_file_time", "forecast_means", "needed_hours", "temperature_at_ticks",
]
