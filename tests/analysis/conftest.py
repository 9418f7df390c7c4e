"""SYNTHETIC RunData for the analyser tests.

The runs built here are NOT simulation results: a small inline first-order model (not
ThermalSim's plant) driven by a made-up schedule, occupancy and outdoor temperature, so the
analyser has plausible-looking arrays to tabulate and plot. Run ids start with "synthetic-" and
the metadata says ``"synthetic": True``.
"""
from __future__ import annotations

import numpy as np
import pytest

from thermalsim.recording.rundata import RunData

P1, P4 = 0.2466, 5.4668  # linear-PMV coefficients (copied, so the fixture does not call the code under test)


def make_synthetic_run(season: str = "winter", days: int = 1, tick_s: int = 30, n_rooms: int = 5,
                       empty_room: bool = True, start_date: str = "2016-01-15") -> RunData:
    """A deterministic SYNTHETIC run (see the module docstring)."""
    rng = np.random.default_rng(7)
    per_day = 86400 // tick_s
    n = days * per_day
    sim = np.arange(n, dtype=np.int64) * tick_s
    hour = (sim % 86400) / 3600.0
    rooms = tuple(f"room{i + 1}" for i in range(n_rooms))
    band = (21.0, 23.0) if season == "winter" else (23.0, 25.0)

    occ = np.zeros((n, n_rooms), dtype=np.uint8)
    for r in range(n_rooms):
        if empty_room and r == n_rooms - 1:
            continue  # one room is never occupied: its discomfort is NaN with a note
        arrive, leave = 8.75 + 0.25 * r, 16.5 + 0.3 * r
        occ[:, r] = (hour >= arrive) & (hour < leave) & ~((hour >= 12.0) & (hour < 12.5 + 0.25 * r))
    hvac_on = (hour >= 7.0) & (hour < 18.0)
    t_out = (-6.0 + 4.0 * np.sin(2 * np.pi * (hour - 9.0) / 24.0)) if season == "winter" else (
        25.0 + 7.0 * np.sin(2 * np.pi * (hour - 9.0) / 24.0))
    u = np.where(hvac_on, 30.0 if season == "winter" else 20.0, 24.0 if season == "winter" else 25.0)
    flow = np.where(hvac_on[:, None], 0.06 + 0.008 * np.arange(n_rooms)[None, :], 0.03) * np.ones((n, n_rooms))
    r_frac = np.where(hvac_on, 0.8, 0.5)

    c, c_oc, a_ex, a_in, rs = 2000.0, 200.0, 0.048, 0.1425, 1.204 * 1.003
    t_un = np.empty((n, n_rooms))
    t_oc = np.empty((n, n_rooms))
    delta = np.zeros(n_rooms)
    temp = np.full(n_rooms, 21.0 if season == "winter" else 24.0)
    fan = np.zeros((n, n_rooms))
    heat = np.zeros((n, n_rooms))
    for k in range(n):
        t_un[k] = temp
        t_oc[k] = temp + delta
        o = occ[k].astype(float)
        if season == "winter":
            heat[k] = np.where((o > 0) & (t_oc[k] < band[0] + 0.3), 1.0, 0.0)
        else:
            fan[k] = np.where(o > 0, np.clip(0.6 * (t_oc[k] - (band[1] - 0.5)), 0.0, 1.1), 0.0)
        q_he = 0.7 * heat[k]
        d_temp = (rs * flow[k] * (u[k] - temp) + a_ex * (t_out[k] - temp) + 0.1 * o + a_in * delta) / c
        d_delta = (0.1 * o + q_he - a_in * delta) / c_oc
        temp = temp + tick_s * d_temp + 0.002 * rng.standard_normal(n_rooms)
        delta = delta + tick_s * d_delta

    v_tot = flow.sum(axis=1)
    t_mx = r_frac * t_un.mean(axis=1) + (1 - r_frac) * t_out
    t_cu = np.minimum(u, t_mx)
    heating = rs * v_tot * (u - t_cu) / 0.9
    cooling = rs * v_tot * (t_mx - t_cu) / 0.9
    fan_kw = 0.094 * v_tot ** 2
    spot = 0.7 * heat.sum(axis=1)
    power = heating + cooling + fan_kw + spot

    predicted = {}
    for k in range(0, n, 20):  # forecasts every 10 min: actual occupancy shifted by 30 min (an error)
        horizon = np.zeros((n_rooms, 144), dtype=np.uint8)
        for j in range(144):
            a = k + 60 + j * 20
            if a < n:
                horizon[:, j] = occ[a:a + 20].max(axis=0)
        predicted[k] = horizon

    return RunData(
        run_id=f"synthetic-{season}-{days}d", metadata={"synthetic": True, "controller": {"kind": "synthetic"},
                                                       "run": {"warmup_days": 0}},
        tick_s=tick_s, room_ids=rooms, start_date=start_date, season=season,
        pmv_low=np.full(n_rooms, P1 * band[0] - P4), pmv_high=np.full(n_rooms, P1 * band[1] - P4),
        t_low_c=np.full(n_rooms, band[0]), t_high_c=np.full(n_rooms, band[1]),
        sim_time_s=sim, t_oc_c=t_oc, t_un_c=t_un, occupied=occ, fan_speed_m_s=fan, heater_duty=heat,
        t_out_c=t_out, power_kw=power, heating_kw=heating, cooling_kw=cooling, fan_kw=fan_kw,
        spot_heater_kw=spot, supply_temp_c=u, recirc_fraction=r_frac, room_flow_m3_s=flow,
        predicted_occupancy=predicted,
    )


@pytest.fixture(scope="module")
def synthetic_winter_run() -> RunData:
    """SYNTHETIC one-day winter run, 5 rooms (room5 never occupied)."""
    return make_synthetic_run("winter")


@pytest.fixture(scope="module")
def synthetic_summer_run() -> RunData:
    """SYNTHETIC one-day summer run with SPOT fans, 5 rooms (room5 never occupied)."""
    return make_synthetic_run("summer", start_date="2016-07-15")


@pytest.fixture(scope="module")
def synthetic_run_factory():
    """The SYNTHETIC run builder itself (season, days, ...), for tests that need variants."""
    return make_synthetic_run
