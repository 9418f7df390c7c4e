"""The NS-MPC and SPOT-aware SA-MPC controllers (paper §3.3-3.4) behind the plug-in interface.

``make_mpc_controller(ctx, spot_aware)`` returns an ``MpcController``. Each ``decide`` builds an
``MpcProblem`` from the observation (the controller's own parameter copy, the forecasts, the
supply-temperature hold), solves it with the SCP scheme warm-started from the previous plan
shifted by one step, and returns the first step. Fallbacks: a failed or over-budget solve
returns the previous plan shifted (status "fallback-shifted") or, without one, the paper's
schedule (status "fallback-schedule"); the reason is in ``Decision.note``.

Options (``ctx.options``; defaults in brackets):
  horizon_steps [ctx.horizon_steps]    MPC horizon in decision periods
  time_budget_s [20]                   wall-clock budget of one solve
  model_params [{}]                    PhysicalParams overrides for the controller's model only
  spot_devices ["season"]              "season": fan in summer, heater in winter; "both"
  spot_only_occupied [true]            SPOT acts only at predicted-occupied steps
  comfort_margin_k [0.05]              tighten the band by this much [K] (grid-point coverage, docs/mpc.md)
  limit_margin_k [0.01]                tighten the 18..28 degC room limits by this much [K] (grid points only)
  occupant_heat_comfort ["robust"]     "robust": the lower comfort bound assumes no occupant heat in the
                                       horizon (see MpcProblem.comfort_bounds_at); "nominal": as predicted
  penalty_comfort_kwh_per_k [100], penalty_limits_kwh_per_k [1000]
  scp_update ["direct"]                "direct" | "pyomo" (see scp.py)
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation
from thermalsim.control.mpc.dynamics import PLANT_MODELS
from thermalsim.control.mpc.options import MPC_OPTIONS
from thermalsim.control.mpc.problem import MpcProblem, Plan, room_flows
from thermalsim.control.mpc.scp import ScpMpcSolver, ScpOptions, ScpResult
from thermalsim.physics.comfort import P1

DEFAULT_COMFORT_MARGIN_K = 0.05
DEFAULT_OCCUPANT_HEAT_COMFORT = "robust"
DEFAULT_LIMIT_MARGIN_K = 0.01
KNOWN_OPTIONS = frozenset(MPC_OPTIONS)


def _fit(arr: np.ndarray, h: int) -> np.ndarray:
    """First ``h`` entries along the last axis; a shorter forecast is extended with its last value."""
    a = np.asarray(arr, dtype=float)
    if a.shape[-1] >= h:
        return a[..., :h]
    pad = np.repeat(a[..., -1:], h - a.shape[-1], axis=-1)
    return np.concatenate([a, pad], axis=-1)


def problem_from_observation(ctx: ControllerContext, obs: Observation, *, spot_aware: bool,
                             u_hold_c: float | None, options: dict[str, Any] | None = None,
                             name: str = "") -> MpcProblem:
    """The MPC instance of one decision (everything the solvers need, see ``MpcProblem``)."""
    opts = dict(ctx.options if options is None else options)
    unknown = sorted(set(opts) - KNOWN_OPTIONS)
    if unknown:
        raise ValueError(f"unknown MPC option(s) {unknown}; known: {sorted(KNOWN_OPTIONS)}")
    if ctx.plant_model not in PLANT_MODELS:
        raise ValueError(f"MPC supports plant_model in {PLANT_MODELS}, got {ctx.plant_model!r}")
    b = ctx.building
    h = int(opts.get("horizon_steps", ctx.horizon_steps))
    override = dict(opts.get("model_params", {}))
    rooms = [p.with_overrides(override) if override else p for p in b.room_params]
    ahu = b.ahu_params.with_overrides(override) if override else b.ahu_params
    rp = {
        "rho_sigma": [p.rho_sigma_kj_m3_k for p in rooms], "c_room": [p.c_room_kj_k for p in rooms],
        "c_oc": [p.c_oc_kj_k for p in rooms], "alpha_ex": [p.alpha_ex_kw_k for p in rooms],
        "alpha_in": [p.alpha_in_kw_k for p in rooms], "q_ap": [p.q_ap_kw for p in rooms],
        "q_oc": [p.q_oc_kw for p in rooms], "q_he": [p.q_he_kw for p in rooms],
    }
    ids = list(b.room_ids)
    channels: list[list[int]] = []
    zones: list[list[int]] = []
    for z in b.zones:
        idx = [ids.index(r) for r in z.room_ids]
        if z.damper == "equal-split":
            zones.append([len(channels)])
            channels.append(idx)
        else:
            zones.append(list(range(len(channels), len(channels) + len(idx))))
            channels.extend([[i] for i in idx])
    period_s = ctx.decision_period_ticks * ctx.tick_s
    lt = obs.local_time
    into_hour_s = lt.minute * 60 + lt.second
    u_period = max(1, ctx.supply_temp_period_ticks // ctx.decision_period_ticks)
    phase = int(round(into_hour_s / period_s)) % u_period
    devices = opts.get("spot_devices", "season")
    if devices not in ("season", "both"):
        raise ValueError(f"option spot_devices must be 'season' or 'both', got {devices!r}")
    heater = spot_aware and (devices == "both" or ctx.season == "winter")
    fan = spot_aware and (devices == "both" or ctx.season == "summer")
    occ = (_fit(obs.occupancy_forecast, h) > 0.5).astype(int)
    return MpcProblem(
        name=name or f"{ctx.season}-t{obs.sim_time_s}", season=ctx.season, room_params=rp,
        ahu_rho_sigma=ahu.rho_sigma_kj_m3_k, eta_heating=ahu.eta_heating, eta_cooling=ahu.eta_cooling,
        k_fan_kw_s2_m6=ahu.k_fan_kw_s2_m6, channel_rooms=channels, zone_channels=zones,
        zone_min_flow_occupied_m3_s=[z.min_flow_occupied_m3_s for z in b.zones],
        zone_max_flow_m3_s=[z.max_flow_m3_s for z in b.zones],
        t_low_c=[c.t_low_c for c in ctx.comfort], t_high_c=[c.t_high_c for c in ctx.comfort],
        t0_c=[float(x) for x in obs.t_base_c], delta0_k=[float(x) for x in obs.delta_k],
        t_out_c=[float(x) for x in _fit(obs.weather_forecast_c, h)], occupancy=occ.tolist(),
        u_phase_steps=phase, u_period_steps=u_period, u_hold_c=u_hold_c if phase != 0 else None,
        supply_temp_min_c=b.ahu.supply_temp_min_c, supply_temp_max_c=b.ahu.supply_temp_max_c,
        recirc_min=b.ahu.recirc_min, recirc_max=b.ahu.recirc_max,
        room_temp_min_c=b.room_temp_min_c + float(opts.get("limit_margin_k", DEFAULT_LIMIT_MARGIN_K)),
        room_temp_max_c=b.room_temp_max_c - float(opts.get("limit_margin_k", DEFAULT_LIMIT_MARGIN_K)),
        n_sub=ctx.decision_period_ticks, tau_s=float(ctx.tick_s), single_region=ctx.plant_model == "single-region",
        heater_available=heater, fan_available=fan, spot_only_occupied=bool(opts.get("spot_only_occupied", True)),
        comfort_margin_k=float(opts.get("comfort_margin_k", DEFAULT_COMFORT_MARGIN_K)),
        occupant_heat_comfort=str(opts.get("occupant_heat_comfort", DEFAULT_OCCUPANT_HEAT_COMFORT)),
        penalty_comfort_kwh_per_k=float(opts.get("penalty_comfort_kwh_per_k", 100.0)),
        penalty_limits_kwh_per_k=float(opts.get("penalty_limits_kwh_per_k", 1000.0)),
        meta={"local_time": lt.isoformat(), "tick": obs.tick, "spot_aware": spot_aware},
    )


def shift_plan(plan: Plan, steps: int = 1) -> Plan:
    """The plan moved ``steps`` intervals forward, the last interval repeated (warm start)."""
    def sh(a: np.ndarray | None) -> Any:
        if a is None:
            return None
        a = np.asarray(a, dtype=float)
        return np.concatenate([a[..., steps:], np.repeat(a[..., -1:], steps, axis=-1)], axis=-1)
    return Plan(sh(plan.flow_m3_s), sh(plan.supply_temp_c), sh(plan.heater_duty), sh(plan.recirc),
                sh(plan.fan_effect_pmv))


@dataclass
class MpcController:
    """NS-MPC (``spot_aware=False``) or SA-MPC (``True``); see the module docstring."""

    context: ControllerContext
    spot_aware: bool
    name: str = ""
    last_result: ScpResult | None = None
    last_problem: MpcProblem | None = None
    last_warm: Plan | None = None
    _solver: ScpMpcSolver | None = None
    _plan: Plan | None = None
    _last_u: float | None = None
    solve_times_s: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.name = self.name or ("mpc-sa" if self.spot_aware else "mpc-ns")
        opts = self.context.options
        unknown = sorted(set(opts) - KNOWN_OPTIONS)
        if unknown:
            raise ValueError(f"unknown MPC option(s) {unknown}; known: {sorted(KNOWN_OPTIONS)}")
        self._scp_options = ScpOptions(time_budget_s=float(opts.get("time_budget_s", 20.0)),
                                       update=str(opts.get("scp_update", "direct")),
                                       max_iter=int(opts.get("scp_max_iter", 40)),
                                       polish_first=bool(opts.get("scp_polish_first", True)))

    def decide(self, obs: Observation) -> Decision:
        prev_u = obs.previous.supply_temp_c if obs.previous is not None else self._last_u
        pb = problem_from_observation(self.context, obs, spot_aware=self.spot_aware, u_hold_c=prev_u)
        self.last_problem = pb
        warm = shift_plan(self._plan) if self._plan is not None else None
        self.last_warm = warm
        t0 = time.perf_counter()
        try:
            if self._solver is None or not self._solver.matches(pb):
                self._solver = ScpMpcSolver(pb, self._scp_options)
            res = self._solver.solve(pb, warm)
            err = None if res.status in ("ok", "max-iter") else res.status
        except Exception as exc:  # noqa: BLE001 - any solver failure must fall back to a safe action
            res, err = None, f"{type(exc).__name__}: {exc}"
        self.solve_times_s.append(time.perf_counter() - t0)
        if err is not None:
            return self._fallback(obs, pb, err)
        assert res is not None          # err is None only after a solve returned
        self.last_result = res
        self._plan = res.plan
        note = f"scp {res.iterations} it, {res.wall_s * 1e3:.0f} ms" + ("" if res.status == "ok" else f" ({res.status})")
        return self._decision_from_plan(pb, res.plan, "ok", _first_slack(pb, res), note)

    def _decision_from_plan(self, pb: MpcProblem, plan: Plan, status: str, slack: float, note: str) -> Decision:
        v = room_flows(pb, plan.flow_m3_s)[:, 0]
        u = float(plan.supply_temp_c[0])
        if pb.u_hold_c is not None:
            u = float(pb.u_hold_c)
        r = float(plan.recirc[0]) if plan.recirc is not None else pb.recirc_max
        self._last_u = u
        s = plan.heater_duty[:, 0] if self.spot_aware else np.zeros(0)
        w = (plan.fan_effect_pmv[:, 0] if plan.fan_effect_pmv is not None else np.zeros(pb.n_rooms)) \
            if self.spot_aware else np.zeros(0)
        return Decision(supply_temp_c=u, recirc_fraction=r, room_flow_m3_s=np.asarray(v, dtype=float),
                        status=status, comfort_slack_k=float(slack), planned_heater_duty=np.asarray(s, float),
                        planned_fan_effect_pmv=np.asarray(w, float), note=note)

    def _fallback(self, obs: Observation, pb: MpcProblem, reason: str) -> Decision:
        if self._plan is not None:
            self._plan = shift_plan(self._plan)
            plan = self._plan
            c_lo, c_hi = pb.channel_bounds()
            plan = Plan(np.clip(plan.flow_m3_s, c_lo, c_hi), plan.supply_temp_c, plan.heater_duty, plan.recirc,
                        plan.fan_effect_pmv)
            return self._decision_from_plan(pb, plan, "fallback-shifted", 0.0, f"solve failed ({reason}); previous plan shifted")
        from thermalsim.control.schedule import ScheduleController
        d = ScheduleController(self.context, "paper").decide(obs)
        u = float(pb.u_hold_c) if pb.u_hold_c is not None else d.supply_temp_c
        self._last_u = u
        n = pb.n_rooms
        return Decision(u, d.recirc_fraction, d.room_flow_m3_s, status="fallback-schedule",
                        planned_heater_duty=np.zeros(n if self.spot_aware else 0),
                        planned_fan_effect_pmv=np.zeros(n if self.spot_aware else 0),
                        note=f"solve failed ({reason}); paper schedule used")


def _first_slack(pb: MpcProblem, res: ScpResult) -> float:
    """Largest comfort slack [K] of the plan, excluding the initial state (not controllable)."""
    ev = res.evaluation
    t_oc = ev.t_c + ev.delta_k
    w = ev.fan_effect_pmv
    worst = 0.0
    ds = pb.heater_offset_k(res.plan.heater_duty) if pb.occupant_heat_comfort == "robust" else 0.0 * t_oc
    for e in (0, 1):
        lo, hi = pb.comfort_bounds_at(e)
        y = t_oc[:, e:pb.horizon + e] - w / P1
        viol = np.maximum(np.maximum(lo - (y - ds[:, e:pb.horizon + e]), y - hi), 0.0)
        if e == 0:
            viol[:, 0] = 0.0
        viol = np.nan_to_num(viol, nan=0.0, posinf=0.0, neginf=0.0)
        worst = max(worst, float(viol.max()))
    return worst


def make_mpc_controller(ctx: ControllerContext, spot_aware: bool) -> MpcController:
    """Factory used by ``thermalsim.control.registry`` ("mpc-ns", "mpc-sa")."""
    return MpcController(ctx, spot_aware=spot_aware)
