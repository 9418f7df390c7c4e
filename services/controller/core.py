"""Controller core: builds an Observation every decision tick and publishes the command.

Requires at every tick: plant/rooms, occupancy/actual (to know recent measured occupancy),
weather/actual. At decision ticks (every 10 min) also weather/forecast and
occupancy/forecast, and - with SPOT - the SPOT commands of the previous tick. The command is
published at tick k and holds for ``decision_period_ticks`` ticks. The supply temperature may
change only on the hour (paper §3.3): at other decisions the previous u is kept. An exception
in a controller never stops the run: the schedule controller's command is used and the fault
is recorded (status 'fallback-schedule', an ErrorReport).

Every number of the published command is projected onto the bounds its message schema states
before encoding (``project_onto_schema``; moves above 1e-9 are counted in the note), so rounding
in a controller never stops a run. For a controller that solves something worth timing (it sets
``publishes_diagnostics``: the MPC), the wall-clock and CPU time of each decision go to the
diagnostics topic ``diag/controller`` (machine-dependent, skipped by identity checks), never into
the command; the recordings of the other controllers are unchanged, byte for byte.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation
from thermalsim.control.registry import controller_spec, make_controller, restrict_observation
from thermalsim.control.schedule import ScheduleController
from thermalsim.protocols import AhuCommand, Diagnostics, ErrorReport
from thermalsim.runtime.core import Outbound, ServiceCore
from thermalsim.scenario import TICK_S, Scenario

log = logging.getLogger(__name__)

#: a projection onto a schema bound larger than this is reported in the command's note
PROJECTION_REPORT_TOL = 1e-9


def project_onto_schema(cls: type, values: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Clip every number (and every number of a tuple) of ``values`` onto the minimum/maximum the
    message type ``cls`` declares for that field; returns the values and the moves > 1e-9."""
    out = dict(values)
    moved: list[str] = []
    for f in dataclasses.fields(cls):
        lo, hi = f.metadata.get("minimum"), f.metadata.get("maximum")
        if f.name not in out or (lo is None and hi is None):
            continue
        v = out[f.name]
        scalar = isinstance(v, float)
        if not scalar and not (isinstance(v, tuple) and all(isinstance(x, float) for x in v)):
            continue
        arr = np.asarray([v] if scalar else v, dtype=float)
        clipped = np.clip(arr, -np.inf if lo is None else lo, np.inf if hi is None else hi)
        for i in np.flatnonzero(np.abs(clipped - arr) > PROJECTION_REPORT_TOL):
            moved.append(f"{f.name}{'' if scalar else f'[{i}]'} {float(arr[i])!r}->{float(clipped[i])!r}")
        out[f.name] = float(clipped[0]) if scalar else tuple(float(x) for x in clipped)
    return out, moved


def controller_context(sc: Scenario) -> ControllerContext:
    return ControllerContext(
        building=sc.building, season=sc.season, comfort=tuple(sc.comfort_band for _ in sc.rooms),
        start=sc.sim_start, spot_enabled=sc.spot_enabled, tick_s=TICK_S,
        decision_period_ticks=sc.decision_period_ticks, supply_temp_period_ticks=3600 // TICK_S,
        horizon_steps=sc.horizon_steps, plant_model=sc.plant_model, options=dict(sc.controller_options),
    )


class ControllerCore(ServiceCore):
    name = "controller"
    role = "controller"
    history_ticks = 2

    def __init__(self, scenario: Scenario, run_id: str):
        super().__init__()
        self.sc = scenario
        self.run_id = run_id
        self.rooms = scenario.rooms
        self.ctx = controller_context(scenario)
        self.controller = make_controller(scenario.controller, self.ctx)
        self.fallback = ScheduleController(self.ctx, "paper")
        subs = ["plant/rooms", "occupancy/actual", "weather/actual", "weather/forecast", "occupancy/forecast"]
        if scenario.spot_enabled:
            subs.append("spot/*/command")
        self.subscriptions = tuple(subs)
        self.previous: Decision | None = None
        self.recent = np.zeros(len(self.rooms), dtype=np.uint8)

    def is_decision(self, tick: int) -> bool:
        return tick % self.sc.decision_period_ticks == 0

    def required(self, tick: int) -> list[str]:
        req = ["plant/rooms", "occupancy/actual", "weather/actual"]
        if self.is_decision(tick):
            req += ["weather/forecast", "occupancy/forecast"]
            if self.sc.spot_enabled and tick > 0:
                req += [f"spot/{r}/command" for r in self.rooms]
        return req

    def _spot_prev(self, tick: int) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.rooms)
        if not self.sc.spot_enabled or tick == 0:
            return np.zeros(n), np.zeros(n)
        msgs = [self.inbox.get(f"spot/{r}/command", tick - 1) for r in self.rooms]
        return np.array([m.fan_speed_m_s for m in msgs]), np.array([m.heater_duty for m in msgs])

    def observation(self, tick: int) -> Observation:
        rooms = self.inbox.get("plant/rooms", tick)
        occ = self.inbox.get("occupancy/actual", tick)
        wf = self.inbox.get("weather/forecast", tick)
        of = self.inbox.get("occupancy/forecast", tick)
        fan, heat = self._spot_prev(tick)
        return restrict_observation(Observation(
            tick=tick, sim_time_s=tick * TICK_S, local_time=self.ctx.local_time(tick * TICK_S),
            t_oc_c=np.array(rooms.t_oc_c), t_un_c=np.array(rooms.t_un_c), t_base_c=np.array(rooms.t_base_c),
            delta_k=np.array(rooms.delta_k), occupied_now=np.array(occ.occupied, dtype=np.uint8),
            occupied_recent=self.recent.copy(), t_out_now_c=float(self.inbox.get("weather/actual", tick).t_out_c),
            weather_forecast_c=np.array(wf.t_out_c), occupancy_forecast=np.array(of.occupied, dtype=np.uint8),
            spot_fan_m_s=fan, spot_heater_duty=heat, previous=self.previous,
        ), controller_spec(self.sc.controller))

    def step(self, tick: int) -> list[Outbound]:
        out: list[Outbound] = []
        occ_now = np.array(self.inbox.get("occupancy/actual", tick).occupied, dtype=np.uint8)
        if self.is_decision(tick):
            obs = self.observation(tick)
            wall0, cpu0 = time.perf_counter(), time.process_time()
            try:
                decision = self.controller.decide(obs)
            except Exception as exc:  # a controller fault must not stop the building
                log.exception("controller %s failed at tick %d; using the schedule", self.controller.name, tick)
                d = self.fallback.decide(obs)
                decision = Decision(d.supply_temp_c, d.recirc_fraction, d.room_flow_m3_s, status="fallback-schedule",
                                    note=f"controller error: {type(exc).__name__}: {exc}"[:500])
                out.append(("svc/controller/error", ErrorReport(
                    run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name,
                    topic="control/ahu", reason=decision.note)))
            on_the_hour = obs.local_time.minute == 0 and obs.local_time.second == 0
            u = decision.supply_temp_c
            note = decision.note
            if self.previous is not None and not on_the_hour and abs(u - self.previous.supply_temp_c) > 1e-9:
                note = f"{note}; u held at {self.previous.supply_temp_c:.3f} (changes only on the hour)"
                u = self.previous.supply_temp_c
            decision = Decision(u, decision.recirc_fraction, np.asarray(decision.room_flow_m3_s, dtype=float),
                                decision.status, decision.comfort_slack_k, decision.planned_heater_duty,
                                decision.planned_fan_effect_pmv, note)
            self.previous = decision
            out.append(("control/ahu", self._command(tick, decision)))
            if getattr(self.controller, "publishes_diagnostics", False):   # a solver worth timing (the MPC)
                out.append(self._diagnostics(tick, time.perf_counter() - wall0, time.process_time() - cpu0))
            self.recent = occ_now.copy()      # recent = measured occupancy since this decision
        else:
            self.recent = np.maximum(self.recent, occ_now)
        return out

    # ----- publication: the command inside its schema bounds, and the decision's timings -----
    def _command(self, tick: int, decision: Decision) -> AhuCommand:
        values, moved = project_onto_schema(AhuCommand, dict(
            supply_temp_c=float(decision.supply_temp_c), recirc_fraction=float(decision.recirc_fraction),
            room_flow_m3_s=tuple(float(v) for v in decision.room_flow_m3_s),
            comfort_slack_k=float(max(decision.comfort_slack_k, 0.0)),
            planned_heater_duty=tuple(float(x) for x in decision.planned_heater_duty),
            planned_fan_effect_pmv=tuple(float(x) for x in decision.planned_fan_effect_pmv)))
        note = decision.note
        if moved:
            note = f"{note}; {len(moved)} value(s) projected onto the schema bounds: " + ", ".join(moved[:4])
        return AhuCommand(run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name,
                          controller=self.controller.name, room_ids=self.rooms,
                          valid_ticks=self.sc.decision_period_ticks, status=decision.status, note=note[:1000],
                          **values)

    def _diagnostics(self, tick: int, wall_s: float, cpu_s: float) -> tuple[str, Diagnostics]:
        detail = f"{self.controller.name} decision"
        extra = getattr(self.controller, "last_diagnostic_detail", "")
        if extra:
            detail = f"{detail}: {extra}"
        return ("diag/controller", Diagnostics(run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name,
                                               wall_ms=max(wall_s, 0.0) * 1e3, cpu_ms=max(cpu_s, 0.0) * 1e3,
                                               detail=detail[:500]))
