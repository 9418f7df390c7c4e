"""A run's time series as one table (CSV or Parquet), one row per 30-s tick.

Columns (units in the names):
``time`` (ISO 8601 local standard time of the tick start, no offset: the weather file's time),
``tick``, ``sim_time_s``, ``t_out_c``, ``supply_temp_c``, ``recirc_fraction``,
``flow_total_m3_s``, ``power_kw``, ``heating_kw``, ``cooling_kw``, ``fan_kw``,
``spot_heater_kw``, then per room ``<room>_t_oc_c``, ``<room>_t_un_c``, ``<room>_pmv``
(linear, Eq. 11), ``<room>_occupied``, ``<room>_fan_speed_m_s``, ``<room>_heater_duty``,
``<room>_flow_m3_s`` and, when an ISO result is given, ``<room>_pmv_iso``.
"""
from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pandas as pd

from thermalsim.metrics.kpis import ComfortSeries, comfort_series
from thermalsim.outputs import atomic_path
from thermalsim.recording.rundata import RunData

__all__ = ["timeseries_frame", "write_timeseries", "tick_times"]


def tick_times(run: RunData) -> np.ndarray:
    """Local start time of every tick, datetime64[s] (tick 0 = local midnight of ``run.start_date``)."""
    t0 = np.datetime64(dt.date.fromisoformat(run.start_date), "s")
    return t0 + np.asarray(run.sim_time_s, dtype=np.int64).astype("timedelta64[s]")


def timeseries_frame(run: RunData, comfort: ComfortSeries | None = None) -> pd.DataFrame:
    """The run's arrays as a DataFrame with the columns listed in the module docstring;
    ``comfort`` is the run's PMV (computed here, linear only, when not given)."""
    comfort = comfort if comfort is not None else comfort_series(run)
    iso = comfort.iso
    times = tick_times(run)
    cols: dict[str, np.ndarray] = {
        "time": np.datetime_as_string(times, unit="s"),
        "tick": np.asarray(run.sim_time_s, dtype=np.int64) // run.tick_s,
        "sim_time_s": np.asarray(run.sim_time_s, dtype=np.int64),
        "t_out_c": run.t_out_c,
        "supply_temp_c": run.supply_temp_c,
        "recirc_fraction": run.recirc_fraction,
        "flow_total_m3_s": np.asarray(run.room_flow_m3_s, dtype=float).sum(axis=1),
        "power_kw": run.power_kw,
        "heating_kw": run.heating_kw,
        "cooling_kw": run.cooling_kw,
        "fan_kw": run.fan_kw,
        "spot_heater_kw": run.spot_heater_kw,
    }
    pmv = comfort.pmv
    for r, room in enumerate(run.room_ids):
        cols[f"{room}_t_oc_c"] = run.t_oc_c[:, r]
        cols[f"{room}_t_un_c"] = run.t_un_c[:, r]
        cols[f"{room}_pmv"] = pmv[:, r]
        cols[f"{room}_occupied"] = np.asarray(run.occupied[:, r], dtype=np.uint8)
        cols[f"{room}_fan_speed_m_s"] = run.fan_speed_m_s[:, r]
        cols[f"{room}_heater_duty"] = run.heater_duty[:, r]
        cols[f"{room}_flow_m3_s"] = run.room_flow_m3_s[:, r]
        if iso is not None:
            cols[f"{room}_pmv_iso"] = iso.pmv[:, r]
    n = run.n_ticks
    for name, values in cols.items():
        if np.shape(values)[0] != n:
            raise ValueError(f"run {run.run_id}: column {name} has {np.shape(values)[0]} rows, expected {n}")
    return pd.DataFrame(cols)


def write_timeseries(run: RunData, path: str | Path, comfort: ComfortSeries | None = None) -> Path:
    """Write the run's time series to ``path``: ``.csv`` (UTF-8, header row, '.' decimals, full
    float precision) or ``.parquet`` (pyarrow), crash-safe (temporary name, then renamed).
    Returns the path written."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise ValueError(f"{p}: unknown time-series format {suffix!r}; use .csv or .parquet")
    frame = timeseries_frame(run, comfort)
    with atomic_path(p) as tmp:
        if suffix == ".csv":
            frame.to_csv(tmp, index=False)
        else:
            frame.to_parquet(tmp, index=False, engine="pyarrow")
    return p
