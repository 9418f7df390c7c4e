"""The NS-MPC and SPOT-aware SA-MPC controllers (paper §3.3-3.4) behind the plug-in interface.

``make_mpc_controller(ctx, spot_aware)`` returns an ``MpcController``. Each ``decide`` builds an
``MpcProblem`` from the observation (``problem_from_observation``: the controller's own
parameter copy, the forecasts, the supply-temperature hold), solves it with the SCP scheme
warm-started from the previous plan shifted by one step, and returns the first step, projected
onto its bounds. Fallbacks: a failed solve returns the previous plan shifted (status
"fallback-shifted") or, without one, the paper's schedule (status "fallback-schedule"); the
reason is in ``Decision.note``. If the wall-clock safety net stopped the solve, the best plan
found is used and the status says so ("wallclock-guard"); no other limit depends on time.

Options: ``thermalsim.control.mpc.options.MPC_OPTIONS`` (declared there with their defaults,
explained in docs/mpc.md §3 and §7).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation
from thermalsim.control.mpc.dynamics import PLANT_MODELS
from thermalsim.control.mpc.options import MPC_OPTIONS
from thermalsim.control.mpc.problem import MpcProblem, Plan, room_flows
from thermalsim.physics.comfort import FAN_MAX_EFFECT_PMV, P1

DEFAULT_COMFORT_MARGIN_K = 0.05
DEFAULT_OCCUPANT_HEAT_COMFORT = "robust"
DEFAULT_LIMIT_MARGIN_K = 0.01
DEFAULT_TIME_BUDGET_S = 60.0
KNOWN_OPTIONS = frozenset(MPC_OPTIONS)
SOLVERS = ("lp", "legacy")
#: a projection onto a bound larger than this is reported in the command's note
PROJECTION_REPORT_TOL = 1e-9
WALLCLOCK_GUARD_STATUS = "wallclock-guard"


def _fit(arr: np.ndarray, h: int) -> np.ndarray:
    """First ``h`` entries along the last axis; a shorter forecast is extended with its last value."""
    a = np.asarray(arr, dtype=float)
    if a.shape[-1] >= h:
        return a[..., :h]
    pad = np.repeat(a[..., -1:], h - a.shape[-1], axis=-1)
    return np.concatenate([a, pad], axis=-1)


def _row_margin_option(value: object) -> float | None:
    """``lp_row_margin_k`` of the scenario: None for 'auto' (rows by need by problem size, ``ScpOptions``), else [K]."""
    return None if value == "auto" else float(value)  # type: ignore[arg-type]  # validated by options.py


def problem_from_observation(ctx: ControllerContext, obs: Observation, *, spot_aware: bool,
                             u_hold_c: float | None, options: dict[str, Any] | None = None,
                             name: str = "") -> MpcProblem:
    """The MPC instance of one decision (everything the solvers need, see ``MpcProblem``).

    This is the only place the MPC reads the plant's model state from the observation
    (``t_base_c``, ``delta_k``): a state estimator replaces it here."""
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
    # the plant's model state (to be replaced by a state estimator fed by measurements)
    t0_c = [float(x) for x in obs.t_base_c]
    delta0_k = [float(x) for x in obs.delta_k]
    return MpcProblem(
        name=name or f"{ctx.season}-t{obs.sim_time_s}", season=ctx.season, room_params=rp,
        ahu_rho_sigma=ahu.rho_sigma_kj_m3_k, eta_heating=ahu.eta_heating, eta_cooling=ahu.eta_cooling,
        k_fan_kw_s2_m6=ahu.k_fan_kw_s2_m6, channel_rooms=channels, zone_channels=zones,
        zone_min_flow_occupied_m3_s=[z.min_flow_occupied_m3_s for z in b.zones],
        zone_max_flow_m3_s=[z.max_flow_m3_s for z in b.zones],
        t_low_c=[c.t_low_c for c in ctx.comfort], t_high_c=[c.t_high_c for c in ctx.comfort],
        t0_c=t0_c, delta0_k=delta0_k,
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


def _alien_option(value: object) -> bool | str:
    """``lp_alien_start_basis``: true, false or "unrepaired" (docs/mpc.md §7)."""
    if isinstance(value, bool) or value == "unrepaired":
        return value  # type: ignore[return-value]  # a bool or the one accepted name
    raise ValueError(f"option lp_alien_start_basis must be true, false or 'unrepaired', got {value!r}")


def shift_plan(plan: Plan, steps: int = 1) -> Plan:
    """The plan moved ``steps`` intervals forward, the last interval repeated (warm start)."""
    def sh(a: np.ndarray | None) -> Any:
        if a is None:
            return None
        a = np.asarray(a, dtype=float)
        return np.concatenate([a[..., steps:], np.repeat(a[..., -1:], steps, axis=-1)], axis=-1)
    return Plan(sh(plan.flow_m3_s), sh(plan.supply_temp_c), sh(plan.heater_duty), sh(plan.recirc),
                sh(plan.fan_effect_pmv))


@dataclass(frozen=True)
class FirstStep:
    """The first interval of a plan as commanded, every value inside its bounds."""

    supply_temp_c: float
    recirc_fraction: float
    room_flow_m3_s: np.ndarray
    heater_duty: np.ndarray
    fan_effect_pmv: np.ndarray
    n_projected: int                   # values moved by more than PROJECTION_REPORT_TOL
    projected: tuple[str, ...]         # which (name[index] before -> after), for the note


def project_first_step(pb: MpcProblem, plan: Plan, *, spot_aware: bool) -> FirstStep:
    """Project the plan's first interval onto the equipment bounds the problem states.

    The LP's solution meets its bounds only to the solver's tolerance (a heater duty of
    1.0000000000000224 once stopped a run at the message schema's maximum 1.0), so every value
    is clipped: u to [u_min, u_max] (the hold value when held), r to [r_min, r_max], channel flows
    to [0, the zone maximum] with a zone's total scaled down to its maximum, heater duty to
    [0, 1] and the fan effect to [0, P2^2/(4 P3)] (paper Eq. 11). Moves above
    ``PROJECTION_REPORT_TOL`` are counted."""
    moved: list[str] = []

    def clip(name: str, x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        y = np.clip(x, lo, hi)
        for i in np.flatnonzero(np.abs(y - x) > PROJECTION_REPORT_TOL):
            moved.append(f"{name}[{i}] {float(x.flat[i])!r}->{float(y.flat[i])!r}")
        return y

    u = float(pb.u_hold_c) if pb.u_hold_c is not None else float(plan.supply_temp_c[0])
    u = float(clip("supply_temp_c", np.array([u]), pb.supply_temp_min_c, pb.supply_temp_max_c)[0])
    r_plan = float(plan.recirc[0]) if plan.recirc is not None else pb.recirc_max
    r = float(clip("recirc_fraction", np.array([r_plan]), pb.recirc_min, pb.recirc_max)[0])
    chan = clip("channel_flow_m3_s", np.asarray(plan.flow_m3_s, float)[:, 0], 0.0,
                np.array([pb.zone_max_flow_m3_s[z] for z, chans in enumerate(pb.zone_channels) for _ in chans]))
    for z, chans in enumerate(pb.zone_channels):
        total = float(chan[chans].sum())
        if total > pb.zone_max_flow_m3_s[z]:
            if total - pb.zone_max_flow_m3_s[z] > PROJECTION_REPORT_TOL:
                moved.append(f"zone[{z}] total {total!r}->{pb.zone_max_flow_m3_s[z]!r}")
            chan[chans] *= pb.zone_max_flow_m3_s[z] / total
    flows = room_flows(pb, chan[:, None])[:, 0]
    n = pb.n_rooms
    if spot_aware:
        s = clip("planned_heater_duty", np.asarray(plan.heater_duty, float)[:, 0], 0.0, 1.0)
        w_plan = plan.fan_effect_pmv[:, 0] if plan.fan_effect_pmv is not None else np.zeros(n)
        w = clip("planned_fan_effect_pmv", w_plan, 0.0, FAN_MAX_EFFECT_PMV)
    else:
        s, w = np.zeros(0), np.zeros(0)
    return FirstStep(u, r, np.asarray(flows, float), s, w, len(moved), tuple(moved))


@dataclass
class MpcController:
    """NS-MPC (``spot_aware=False``) or SA-MPC (``True``); see the module docstring."""

    context: ControllerContext
    spot_aware: bool
    name: str = ""
    last_result: Any = None
    last_problem: MpcProblem | None = None
    last_warm: Plan | None = None
    _solver: Any = None
    _plan: Plan | None = None
    _last_u: float | None = None
    #: machine-dependent figures of the last decision (HiGHS seconds), for the diagnostics topic only
    last_diagnostic_detail: str = ""
    #: the controller service times each decision onto diag/controller (docs/causality.md)
    publishes_diagnostics: bool = True
    decisions: int = field(default=0)

    def __post_init__(self) -> None:
        self.name = self.name or ("mpc-sa" if self.spot_aware else "mpc-ns")
        opts = self.context.options
        unknown = sorted(set(opts) - KNOWN_OPTIONS)
        if unknown:
            raise ValueError(f"unknown MPC option(s) {unknown}; known: {sorted(KNOWN_OPTIONS)}")
        self.solver_kind = str(opts.get("scp_solver", "lp"))
        if self.solver_kind not in SOLVERS:
            raise ValueError(f"option scp_solver must be one of {SOLVERS}, got {self.solver_kind!r}")
        budget = float(opts.get("time_budget_s", DEFAULT_TIME_BUDGET_S))
        max_iter = int(opts.get("scp_max_iter", 40))
        polish_first = bool(opts.get("scp_polish_first", True))
        if self.solver_kind == "lp":
            from thermalsim.control.mpc.scp import ScpOptions
            self._scp_options: Any = ScpOptions(time_budget_s=budget, max_iter=max_iter, polish_first=polish_first,
                                           max_lps=int(opts.get("scp_max_lps", 100)),
                                           lp_iteration_limit=int(opts.get("lp_iteration_limit", 20000)),
                                           lp_row_margin_k=_row_margin_option(opts.get("lp_row_margin_k", "auto")),
                                           skip_feasible_polish=bool(opts.get("scp_skip_feasible_polish", False)),
                                           stop_on_reject=bool(opts.get("scp_stop_on_reject", False)),
                                           reject_stop_factor=float(opts.get("scp_reject_stop_factor", 3.0)),
                                           tol_rel=float(opts.get("scp_tol_rel", 3e-5)),
                                           block_after_steps=int(opts.get("scp_block_after_steps", 0)),
                                           repair_basis=str(opts.get("lp_repair_start_basis", "heater")),
                                           polish_simplex=str(opts.get("lp_polish_simplex", "auto")),
                                           carried_tr_simplex=str(opts.get("lp_carried_tr_simplex", "auto")),
                                           start_polish=str(opts.get("scp_start_polish", "auto")),
                                           alien_start_basis=_alien_option(opts.get("lp_alien_start_basis", "unrepaired")),
                                           drop_free_rows=str(opts.get("lp_drop_free_rows", "fan")),
                                           cold_extra_starts=tuple((float(v), float(u)) for v, u in
                                                                   opts.get("scp_cold_extra_starts", [])),
                                           assembly=str(opts.get("scp_assembly", "numpy")))
        else:
            from thermalsim.control.mpc.scp_legacy import ScpOptions as LegacyOptions
            self._scp_options = LegacyOptions(time_budget_s=budget, update=str(opts.get("scp_update", "direct")),
                                              max_iter=max_iter, polish_first=polish_first)

    def _make_solver(self, pb: MpcProblem) -> Any:
        if self.solver_kind == "lp":
            from thermalsim.control.mpc.scp import ScpSolver
            return ScpSolver(pb, self._scp_options)
        from thermalsim.control.mpc.scp_legacy import ScpMpcSolver
        return ScpMpcSolver(pb, self._scp_options)

    def decide(self, obs: Observation) -> Decision:
        prev_u = obs.previous.supply_temp_c if obs.previous is not None else self._last_u
        pb = problem_from_observation(self.context, obs, spot_aware=self.spot_aware, u_hold_c=prev_u)
        self.last_problem = pb
        warm = shift_plan(self._plan) if self._plan is not None else None
        self.last_warm = warm
        self.decisions += 1
        try:
            if self._solver is None or not self._solver.matches(pb):
                self._solver = self._make_solver(pb)
            if self.solver_kind == "lp":
                previous_lp = self.last_result.lp_points if (self.last_result is not None and warm is not None) else None
                res = self._solver.solve(pb, warm, previous_lp)
            else:
                res = self._solver.solve(pb, warm)
        except Exception as exc:  # noqa: BLE001 - any solver failure must fall back to a safe action
            self.last_diagnostic_detail = f"solver exception {type(exc).__name__}"
            return self._fallback(obs, pb, f"{type(exc).__name__}: {exc}")
        guard = res.status in (WALLCLOCK_GUARD_STATUS, "time-budget")
        skipped = ""
        if self.solver_kind == "lp":
            certified = int(getattr(res, "lps_certified", 0))
            skipped = f", LPs not solved: {res.lps_skipped - certified} polish skipped, {certified} certified"
        self.last_diagnostic_detail = (f"{self.solver_kind} solver: {res.status}, HiGHS {res.highs_s * 1e3:.1f} ms{skipped}"
                                       + (" (wall-clock guard fired)" if guard else ""))
        if not (guard or res.status in ("ok", "max-iter", "lp-limit")):
            return self._fallback(obs, pb, res.status)
        self.last_result = res
        self._plan = res.plan
        status = WALLCLOCK_GUARD_STATUS if guard else "ok"
        return self._decision_from_plan(pb, res.plan, status, _first_slack(pb, res), self._solve_note(res))

    def _solve_note(self, res: Any) -> str:
        """Deterministic summary of a solve: counts only (the timings go to the diagnostics topic)."""
        if self.solver_kind == "lp":
            # "(N certified)" counts every LP not solved because its answer was known (certified trust-region
            # LPs and skipped final polishes alike; the wording is kept so that recordings stay comparable):
            # the split is on the diagnostics topic (last_diagnostic_detail)
            note = (f"scp {res.iterations} it, {res.lp_solves} LP ({res.lps_skipped} certified), "
                    f"{res.simplex_iterations} simplex it")
        else:
            note = f"legacy scp {res.iterations} it, {res.lp_solves} LP, {res.simplex_iterations} simplex it"
        if res.status in (WALLCLOCK_GUARD_STATUS, "time-budget"):
            return note + " (stopped by the wall-clock safety net: this result depends on the machine)"
        return note if res.status == "ok" else f"{note} ({res.status})"

    def _decision_from_plan(self, pb: MpcProblem, plan: Plan, status: str, slack: float, note: str) -> Decision:
        first = project_first_step(pb, plan, spot_aware=self.spot_aware)
        if first.n_projected:
            note = f"{note}; projected {first.n_projected} value(s) onto bounds: " + ", ".join(first.projected[:4])
        self._last_u = first.supply_temp_c
        return Decision(supply_temp_c=first.supply_temp_c, recirc_fraction=first.recirc_fraction,
                        room_flow_m3_s=first.room_flow_m3_s, status=status, comfort_slack_k=max(float(slack), 0.0),
                        planned_heater_duty=first.heater_duty, planned_fan_effect_pmv=first.fan_effect_pmv, note=note)

    def _fallback(self, obs: Observation, pb: MpcProblem, reason: str) -> Decision:
        self.last_result = None          # its LP points no longer belong to the plan being shifted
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


def _first_slack(pb: MpcProblem, res: Any) -> float:
    """Largest comfort slack [K] of the plan, excluding the initial state (not controllable).

    The comfort bounds are the solve's own (``ScpResult.static``, the same numbers as
    ``pb.comfort_bounds_at``) when it has them; the heater part is 0 without heater use."""
    ev = res.evaluation
    t_oc = ev.t_c + ev.delta_k
    w = ev.fan_effect_pmv
    worst = 0.0
    duty = np.asarray(res.plan.heater_duty, float)
    robust_heater = pb.occupant_heat_comfort == "robust" and bool(np.any(duty != 0.0))
    ds = pb.heater_offset_k(duty) if robust_heater else 0.0 * t_oc
    sd = getattr(res, "static", None)
    for e in (0, 1):
        lo, hi = (sd.comfort_lo[e], sd.comfort_hi) if sd is not None else pb.comfort_bounds_at(e)
        y = t_oc[:, e:pb.horizon + e] - w / P1
        with np.errstate(invalid="ignore"):
            viol = np.maximum(np.maximum(lo - (y - ds[:, e:pb.horizon + e]), y - hi), 0.0)
        if e == 0:
            viol[:, 0] = 0.0
        viol = np.nan_to_num(viol, nan=0.0, posinf=0.0, neginf=0.0)
        worst = max(worst, float(viol.max()))
    return worst


def make_mpc_controller(ctx: ControllerContext, spot_aware: bool) -> MpcController:
    """Factory used by ``thermalsim.control.registry`` ("mpc-ns", "mpc-sa")."""
    return MpcController(ctx, spot_aware=spot_aware)
