"""A small in-process closed loop for tests and benchmarks: 30-s plant, 10-min controller.

Not the project's runtime (that is services/ + thermalsim.runtime): one function that steps
``thermalsim.physics.two_region_step`` (or ``single_region_step``) every 30 s with forward Euler,
computes the AHU power with ``thermalsim.physics.ahu_power`` from the state at the start of each
tick (as services/plant/core.py does), calls the controller every ``decision_period_ticks`` and,
for SPOT-aware runs, applies a simple SPOT rule per room every tick:

* heater (winter): the MPC's planned duty for the current interval while the room is occupied;
  full duty if the occupied-region PMV is still below the lower bound; off when empty;
* fan (summer): the larger of the MPC's planned effect and the effect needed to bring PMV down to
  the upper bound, while occupied; off when empty.

Perfect prediction: the forecasts handed to the controller are the true 10-min inputs, and the
plant holds them constant over each 10-min interval (occupancy and outdoor temperature).
"""
from __future__ import annotations

import datetime as dt
import time
from dataclasses import dataclass, field

import numpy as np

from thermalsim.control.base import Controller, ControllerContext, Decision, Observation
from thermalsim.physics import RoomState, ahu_power, linear_pmv, mixed_air_temperature, single_region_step, two_region_step
from thermalsim.physics.comfort import FAN_MAX_EFFECT_PMV, P1, fan_cooling_effect, fan_speed_for_effect


@dataclass
class ClosedLoopResult:
    energy_kwh: float
    ahu_energy_kwh: float
    heater_energy_kwh: float
    discomfort_pct: float              # occupied 30-s samples with PMV outside the bounds
    discomfort_tol_pct: float          # the same with a 0.01 K tolerance (DESIGN.md §7.7)
    max_comfort_miss_k: float          # worst miss at an occupied sample [K of T_oc]
    limit_violation_k: float           # worst excursion of any region outside 18..28 degC after the first hour
    decisions: list[Decision] = field(default_factory=list)
    decide_s: list[float] = field(default_factory=list)
    t_oc_c: np.ndarray | None = None   # (ticks+1, n_rooms)
    pmv: np.ndarray | None = None      # (ticks, n_rooms)
    wall_s: float = 0.0


def run_closed_loop(ctx: ControllerContext, controller: Controller, t_out_10min: np.ndarray,
                    occupancy_10min: np.ndarray, *, n_steps: int = 144, spot_rule: bool = False,
                    t_init_c: float = 21.0) -> ClosedLoopResult:
    """Run ``n_steps`` decision periods from ``ctx.start`` (state: every region at ``t_init_c``, Delta = 0).

    ``t_out_10min`` (>= n_steps + horizon,) and ``occupancy_10min`` (n_rooms, >= n_steps + horizon)
    are the true inputs; the controller's forecasts are their next ``ctx.horizon_steps`` values.
    """
    b = ctx.building
    n = b.n_rooms
    params = b.stacked_params()
    per = ctx.decision_period_ticks
    tau = float(ctx.tick_s)
    h = int(ctx.options.get("horizon_steps", ctx.horizon_steps))
    state = RoomState.uniform(n, t_init_c)
    lo = np.array([c.pmv_low for c in ctx.comfort])
    hi = np.array([c.pmv_high for c in ctx.comfort])
    e_ahu = e_he = 0.0
    n_occ = n_bad = n_bad_tol = 0
    worst = lim = 0.0
    decisions: list[Decision] = []
    decide_s: list[float] = []
    t_oc_hist = [state.t_oc_c.copy()]
    pmv_hist = []
    prev: Decision | None = None
    fan_ok = ctx.season == "summer"
    heater_ok = ctx.season == "winter" and ctx.plant_model != "single-region"
    t_wall = time.perf_counter()
    recent = np.zeros(n)
    for step in range(n_steps):
        tick0 = step * per
        occ_now = occupancy_10min[:, step].astype(float)
        obs = Observation(
            tick=tick0, sim_time_s=int(tick0 * tau), local_time=ctx.local_time(int(tick0 * tau)),
            t_oc_c=state.t_oc_c.copy(), t_un_c=state.t_un_c.copy(), t_base_c=state.t_base_c.copy(),
            delta_k=state.delta_k.copy(), occupied_now=occ_now, occupied_recent=recent.copy(),
            t_out_now_c=float(t_out_10min[step]), weather_forecast_c=np.asarray(t_out_10min[step:step + h], float),
            occupancy_forecast=np.asarray(occupancy_10min[:, step:step + h], float),
            spot_fan_m_s=np.zeros(n), spot_heater_duty=np.zeros(n), previous=prev,
        )
        t0 = time.perf_counter()
        d = controller.decide(obs)
        decide_s.append(time.perf_counter() - t0)
        decisions.append(d)
        prev = d
        u = float(np.clip(d.supply_temp_c, b.ahu.supply_temp_min_c, b.ahu.supply_temp_max_c))
        r = float(np.clip(d.recirc_fraction, b.ahu.recirc_min, b.ahu.recirc_max))
        flows = np.clip(np.asarray(d.room_flow_m3_s, float), 0.0, None)
        planned_s = d.planned_heater_duty if d.planned_heater_duty.size == n else np.zeros(n)
        planned_w = d.planned_fan_effect_pmv if d.planned_fan_effect_pmv.size == n else np.zeros(n)
        t_ex = float(t_out_10min[step])
        recent = occ_now.copy()
        for _ in range(per):
            occupied = occ_now
            heater = np.zeros(n)
            fan_effect = np.zeros(n)
            pmv_still = linear_pmv(state.t_oc_c)
            if spot_rule:
                if heater_ok:
                    heater = np.where(occupied > 0, np.where(pmv_still < lo, 1.0, np.clip(planned_s, 0, 1)), 0.0)
                if fan_ok:
                    need = np.clip(pmv_still - hi, 0.0, FAN_MAX_EFFECT_PMV)
                    eff = np.maximum(np.clip(planned_w, 0.0, FAN_MAX_EFFECT_PMV), need)
                    fan_effect = np.where(occupied > 0, fan_cooling_effect(fan_speed_for_effect(eff)), 0.0)
            pmv = pmv_still - fan_effect
            pmv_hist.append(pmv)
            occ_mask = occupied > 0
            n_occ += int(occ_mask.sum())
            miss_k = np.maximum(lo - pmv, pmv - hi) / P1
            n_bad += int((occ_mask & (miss_k > 1e-9)).sum())
            n_bad_tol += int((occ_mask & (miss_k > 0.01)).sum())
            if occ_mask.any():
                worst = max(worst, float(np.max(np.where(occ_mask, miss_k, -np.inf))))
            t_ret = float(np.mean(state.t_un_c))
            t_mx = float(mixed_air_temperature(t_ret, t_ex, r))
            p = ahu_power(total_flow_m3_s=float(flows.sum()), supply_temp_c=u, t_mixed_c=t_mx, heater_duty_sum=0.0,
                          params=b.ahu_params)
            e_ahu += (p.heating_kw + p.cooling_kw + p.fan_kw) * tau / 3600.0
            e_he += float(np.sum(params.q_he_kw * heater)) * tau / 3600.0
            if ctx.plant_model == "single-region":
                t_next = single_region_step(state.t_base_c, supply_temp_c=u, room_flow_m3_s=flows, t_out_c=t_ex,
                                            occupied=occupied, tau_s=tau, params=params)
                state = RoomState(t_base_c=t_next, delta_k=np.zeros(n), t_un_c=t_next.copy())
            else:
                state = two_region_step(state, supply_temp_c=u, room_flow_m3_s=flows, t_out_c=t_ex, occupied=occupied,
                                        heater_duty=heater, tau_s=tau, params=params)
            t_oc_hist.append(state.t_oc_c.copy())
        if step >= 6:
            lim = max(lim, float(np.max([b.room_temp_min_c - state.t_un_c, state.t_un_c - b.room_temp_max_c,
                                         b.room_temp_min_c - state.t_oc_c, state.t_oc_c - b.room_temp_max_c])))
    return ClosedLoopResult(
        energy_kwh=e_ahu + e_he, ahu_energy_kwh=e_ahu, heater_energy_kwh=e_he,
        discomfort_pct=100.0 * n_bad / max(n_occ, 1), discomfort_tol_pct=100.0 * n_bad_tol / max(n_occ, 1),
        max_comfort_miss_k=worst, limit_violation_k=max(lim, 0.0), decisions=decisions, decide_s=decide_s,
        t_oc_c=np.asarray(t_oc_hist), pmv=np.asarray(pmv_hist), wall_s=time.perf_counter() - t_wall,
    )


def make_context(building, season: str, *, start: dt.datetime | None = None, spot: bool = False,
                 options: dict | None = None, horizon_steps: int = 144,
                 plant_model: str = "two-region-conserving") -> ControllerContext:
    """A ControllerContext for the closed loop (season band for every room)."""
    from thermalsim.physics.comfort import ComfortBand
    band = ComfortBand.for_season(season)
    return ControllerContext(building=building, season=season, comfort=tuple(band for _ in building.room_ids),
                             start=start or dt.datetime(2016, 1, 5), spot_enabled=spot, horizon_steps=horizon_steps,
                             plant_model=plant_model, options=dict(options or {}))
