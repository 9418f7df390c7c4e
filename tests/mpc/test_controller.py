"""The MPC controllers behind the plug-in interface: decisions, u hold, fallbacks, closed loop."""
from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pytest

from thermalsim.building import paper_building
from thermalsim.control.mpc import make_mpc_controller
from thermalsim.control.mpc.closedloop import make_context, run_closed_loop
from thermalsim.control.schedule import ScheduleController

INPUTS = json.loads((Path(__file__).parent / "closedloop-inputs.json").read_text(encoding="utf-8"))


def _inputs(season: str):
    return np.asarray(INPUTS["t_out_10min"][season]), np.asarray(INPUTS["occupancy_10min"])


def test_short_loop_holds_u_within_the_hour_and_respects_limits() -> None:
    b = paper_building()
    ctx = make_context(b, "winter", start=dt.datetime(2016, 1, 5, 8, 20), options={"horizon_steps": 36})
    tex, occ = _inputs("winter")
    ctrl = make_mpc_controller(ctx, spot_aware=False)
    r = run_closed_loop(ctx, ctrl, tex[50:], occ[:, 50:], n_steps=6)
    us = [d.supply_temp_c for d in r.decisions]
    assert us[0] == us[1] == us[2] == us[3]          # 08:20..08:50 share the first decision's u
    for d in r.decisions:
        assert d.status == "ok"
        assert 12.0 <= d.supply_temp_c <= 35.0 and 0.0 <= d.recirc_fraction <= 0.8
        assert np.all(d.room_flow_m3_s >= 0) and d.room_flow_m3_s.sum() <= 4.0 + 1e-9


def test_time_budget_exceeded_falls_back_to_schedule() -> None:
    b = paper_building()
    ctx = make_context(b, "summer", options={"horizon_steps": 12, "time_budget_s": 0.0})
    tex, occ = _inputs("summer")
    r = run_closed_loop(ctx, make_mpc_controller(ctx, spot_aware=True), tex, occ, n_steps=2, spot_rule=True)
    assert r.decisions[0].status == "fallback-schedule" and "time-budget" in r.decisions[0].note


@pytest.mark.slow
@pytest.mark.parametrize("season", ["winter", "summer"])
def test_perfect_prediction_day(season: str) -> None:
    """NS and SA keep comfort, respect limits; SA <= NS; energies against both schedules reported."""
    b = paper_building()
    tex, occ = _inputs(season)
    out = {}
    for name in ("paper", "original", "ns", "sa"):
        spot = name == "sa"
        ctx = make_context(b, season, spot=spot)
        ctrl = make_mpc_controller(ctx, spot) if name in ("ns", "sa") else ScheduleController(ctx, name)
        out[name] = run_closed_loop(ctx, ctrl, tex, occ, spot_rule=spot)
    for name in ("ns", "sa"):
        r = out[name]
        assert r.discomfort_tol_pct <= 2.0, (name, r.discomfort_tol_pct)
        assert r.max_comfort_miss_k <= 0.1
        assert r.limit_violation_k <= 1e-6
    assert out["sa"].energy_kwh <= out["ns"].energy_kwh * 1.001
    if season == "summer":      # winter: both schedules freeze the rooms (DESIGN.md §7.3) and use less
        assert out["ns"].energy_kwh < out["paper"].energy_kwh
