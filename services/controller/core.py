"""Controller core: builds an Observation every decision tick and publishes the command.

What the controller service reads follows from what its controller declares it consumes
(``ControllerSpec.consumes`` in thermalsim.control.registry): the measured room
temperatures at decision ticks (always: the schedule fallback needs them), measured occupancy
every tick (``occupied_now`` / ``occupied_recent``), the outdoor temperature and the
forecasts at decision ticks, the SPOT commands of the previous tick. A controller that
consumes the model state (``t_base_c``, ``delta_k``: the MPC) gets it from the state
estimator (thermalsim.control.estimator), fed every tick with the previous tick's measured
occupancy and SPOT heater duty - never from the plant.

The command is published at tick k and holds for ``decision_period_ticks`` ticks. The supply
temperature may change only on the hour (paper §3.3, ``hold_supply_temp``, enforced here for
every controller). An exception in a controller never stops the run: the schedule
controller's command is used and the fault is recorded (status 'fallback-schedule' and an
ErrorReport published before the command).

Every number of the published command is projected onto the bounds its message schema states
before encoding (``project_onto_schema``; moves above 1e-9 are counted in the note), so rounding
in a controller never stops a run. For a controller that solves something worth timing (it sets
``publishes_diagnostics``: the MPC), the wall-clock and CPU time of each decision go to the
diagnostics topic ``diag/<name>`` (machine-dependent, skipped by identity checks), never into
the command; the recordings of the other controllers are unchanged, byte for byte.
Events of a decision (an ErrorReport, the diagnostics) are published before its command, so
the logger always finds them in their own tick.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation, hold_supply_temp
from thermalsim.control.estimator import DeltaObserver
from thermalsim.control.registry import controller_spec, make_controller, restrict_observation
from thermalsim.control.schedule import ScheduleController
from thermalsim.physics.params import PhysicalParams
from thermalsim.protocols import (
    AhuCommand, Diagnostics, ErrorReport, OccupancyActual, OccupancyForecast, RoomStates, SpotCommand, WeatherActual,
    WeatherForecast,
)
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore, TickInputs
from thermalsim.runtime.declare import EVERY_TICK, Every, Input, Output, ServiceSpec, service_spec
from thermalsim.scenario import TICK_S, Scenario

log = logging.getLogger(__name__)

_STATE = frozenset({"t_base_c", "delta_k"})
_OCCUPANCY = frozenset({"occupied_now", "occupied_recent"})
_SPOT = frozenset({"spot_fan_m_s", "spot_heater_duty"})

#: a projection onto a schema bound larger than this is reported in the command's note
PROJECTION_REPORT_TOL = 1e-9


def project_onto_schema(cls: type, values: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Clip every number (and every number of a tuple) of ``values`` onto the minimum/maximum the
    message type ``cls`` declares for that field; returns the values and the moves > 1e-9.

    On Python floats with ``clip_to``: ``np.clip`` bit for bit (a bound replaces a value only
    when the value is strictly beyond it, so NaN and signed zeros pass unchanged), without a
    dozen numpy calls per field at every decision."""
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
        low = -math.inf if lo is None else float(lo)
        high = math.inf if hi is None else float(hi)
        given = [float(v)] if scalar else [float(x) for x in v]
        clipped = [clip_to(x, low, high) for x in given]
        for i, (x, c) in enumerate(zip(given, clipped)):
            if abs(c - x) > PROJECTION_REPORT_TOL:
                moved.append(f"{f.name}{'' if scalar else f'[{i}]'} {x!r}->{c!r}")
        out[f.name] = clipped[0] if scalar else tuple(clipped)
    return out, moved


def clip_to(x: float, low: float, high: float) -> float:
    """``float(np.clip(x, low, high))`` for one float and bounds low <= high, bit for bit."""
    x = low if x < low else x
    return high if x > high else x


def controller_context(sc: Scenario) -> ControllerContext:
    return ControllerContext(
        building=sc.building, season=sc.season, comfort=tuple(sc.comfort_band for _ in sc.rooms),
        start=sc.sim_start, spot_enabled=sc.spot_enabled, tick_s=TICK_S,
        decision_period_ticks=sc.decision_period_ticks, supply_temp_period_ticks=3600 // TICK_S,
        horizon_steps=sc.horizon_steps, plant_model=sc.plant_model, options=dict(sc.controller_options),
    )


def controller_inputs(sc: Scenario) -> tuple[Input, ...]:
    """The controller service's inputs, derived from what its controller consumes."""
    consumes = controller_spec(sc.controller).consumes
    decision = Every(sc.decision_period_ticks)
    inputs = [Input("plant/rooms", RoomStates, decision, description="measured temperatures at t_k")]
    if consumes & (_OCCUPANCY | _STATE):
        inputs.append(Input("occupancy/actual", OccupancyActual, EVERY_TICK, description="measured occupancy"))
    if consumes & _STATE:
        inputs.append(Input("occupancy/actual", OccupancyActual, EVERY_TICK, lag_ticks=1,
                            description="the estimator's occupant heat of tick k-1"))
    if "t_out_now_c" in consumes:
        inputs.append(Input("weather/actual", WeatherActual, decision, description="outdoor temperature now"))
    if "weather_forecast_c" in consumes:
        inputs.append(Input("weather/forecast", WeatherForecast, decision))
    if "occupancy_forecast" in consumes:
        inputs.append(Input("occupancy/forecast", OccupancyForecast, decision))
    if sc.spot_enabled and consumes & (_SPOT | _STATE):
        rate = EVERY_TICK if consumes & _STATE else decision
        inputs += [Input(f"spot/{r}/command", SpotCommand, rate, lag_ticks=1,
                         description="SPOT use of tick k-1 (estimator heater duty; SA plan)") for r in sc.rooms]
    return tuple(inputs)


class ControllerCore(ServiceCore):
    """The central controller service (see the module docstring)."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        sc = ctx.scenario
        return service_spec(ctx.name, "controller", inputs=controller_inputs(sc), long_steps=True,
                            description=f"central controller ({sc.controller})", outputs=(
            Output("control/ahu", AhuCommand, Every(sc.decision_period_ticks), phase="step",
                   description="u, r and room flows for the next decision period"),
        ))

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        super().__init__(ctx, spec)
        scenario = ctx.scenario
        self.sc = scenario
        self.rooms = scenario.rooms
        self.ctx_c = controller_context(scenario)
        self.consumes = controller_spec(scenario.controller).consumes
        self.controller = make_controller(scenario.controller, self.ctx_c)
        self.fallback = ScheduleController(self.ctx_c, "paper")
        self.previous: Decision | None = None
        n = len(self.rooms)
        #: measured occupancy since the last decision, per room (0/1 Python ints between decisions)
        self._recent: list[int] = [0] * n
        self._tracks_occupancy = bool(self.consumes & (_OCCUPANCY | _STATE))
        self.spot_topics = tuple(f"spot/{r}/command" for r in self.rooms) if scenario.spot_enabled else ()
        self.estimator: DeltaObserver | None = None
        if self.consumes & _STATE:
            self.estimator = DeltaObserver(self._model_params(), scenario.plant_model, float(TICK_S), n)
        self.nan_rooms = np.full(n, np.nan)

    def _model_params(self) -> PhysicalParams:
        """The controller's model parameters: the building's, with the MPC's ``model_params``
        overrides (a controller with a wrong model estimates with that model too)."""
        b = self.sc.building
        override = dict(self.sc.controller_options.get("model_params", {}))
        if not override:
            return b.stacked_params()
        return replace(b, room_params=tuple(p.with_overrides(override) for p in b.room_params)).stacked_params()

    def is_decision(self, tick: int) -> bool:
        return tick % self.sc.decision_period_ticks == 0

    def _spot_prev(self, tick: int, inputs: TickInputs) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.rooms)
        if not self.spot_topics or tick == 0 or not self.consumes & _SPOT:
            return np.zeros(n), np.zeros(n)
        msgs = [inputs.get(t, lag=1) for t in self.spot_topics]
        return np.array([m.fan_speed_m_s for m in msgs]), np.array([m.heater_duty for m in msgs])

    def observation(self, tick: int, inputs: TickInputs) -> Observation:
        c = self.consumes
        rooms = inputs.get("plant/rooms")
        t_oc, t_un = np.array(rooms.t_oc_c), np.array(rooms.t_un_c)
        if self.estimator is not None:
            t_base, delta = self.estimator.state(t_un)
        else:
            t_base, delta = self.nan_rooms, self.nan_rooms
        occ_now = (np.array(inputs.get("occupancy/actual").occupied, dtype=np.uint8) if c & (_OCCUPANCY | _STATE)
                   else np.zeros(len(self.rooms), dtype=np.uint8))
        fan, heat = self._spot_prev(tick, inputs)
        return restrict_observation(Observation(
            tick=tick, sim_time_s=tick * TICK_S, local_time=self.ctx_c.local_time(tick * TICK_S),
            t_oc_c=t_oc, t_un_c=t_un, t_base_c=t_base, delta_k=delta, occupied_now=occ_now,
            occupied_recent=np.array(self._recent, dtype=np.uint8),
            t_out_now_c=float(inputs.get("weather/actual").t_out_c) if "t_out_now_c" in c else float("nan"),
            weather_forecast_c=np.array(inputs.get("weather/forecast").t_out_c) if "weather_forecast_c" in c
            else np.zeros(0),
            occupancy_forecast=np.array(inputs.get("occupancy/forecast").occupied, dtype=np.uint8)
            if "occupancy_forecast" in c else np.zeros((len(self.rooms), 0), dtype=np.uint8),
            spot_fan_m_s=fan, spot_heater_duty=heat, previous=self.previous,
        ), controller_spec(self.sc.controller))

    def _advance_estimator(self, tick: int, inputs: TickInputs) -> None:
        if self.estimator is None or tick == 0:
            return
        occ = inputs.get("occupancy/actual", lag=1).occupied
        heat = [inputs.get(t, lag=1).heater_duty for t in self.spot_topics] if self.spot_topics else \
            [0.0] * len(self.rooms)
        self.estimator.advance(np.asarray(occ, dtype=float), np.asarray(heat, dtype=float))

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        self._advance_estimator(tick, inputs)
        occupied = inputs.get("occupancy/actual").occupied if self._tracks_occupancy else None
        if tick % self.sc.decision_period_ticks:            # not a decision tick
            if occupied is not None:
                # np.maximum of the 0/1 values, on the message's ints
                self._recent = [a if a >= b else b for a, b in zip(self._recent, occupied)]
            return []
        out: list[Outbound] = []
        obs = self.observation(tick, inputs)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        try:
            decision = self.controller.decide(obs)
        except Exception as exc:  # a controller fault must not stop the building
            log.exception("controller %s failed at tick %d; using the schedule", self.controller.name, tick)
            d = self.fallback.decide(obs)
            decision = Decision(d.supply_temp_c, d.recirc_fraction, d.room_flow_m3_s, status="fallback-schedule",
                                note=f"controller error: {type(exc).__name__}: {exc}"[:500])
            out.append((f"svc/{self.name}/error", ErrorReport(
                **self.header(tick), topic="control/ahu", reason=decision.note)))
        prev_u = self.previous.supply_temp_c if self.previous is not None else None
        u, held = hold_supply_temp(decision.supply_temp_c, prev_u, obs.local_time)
        note = decision.note
        if held:
            note = f"{note}; u held at {u:.3f} (changes only on the hour)"
        decision = Decision(u, decision.recirc_fraction, np.asarray(decision.room_flow_m3_s, dtype=float),
                            decision.status, decision.comfort_slack_k, decision.planned_heater_duty,
                            decision.planned_fan_effect_pmv, note)
        self.previous = decision
        if getattr(self.controller, "publishes_diagnostics", False):   # a solver worth timing (the MPC)
            out.append(self._diagnostics(tick, time.perf_counter() - wall0, time.process_time() - cpu0))
        out.append(("control/ahu", self._command(tick, decision)))
        if occupied is not None:
            self._recent = list(occupied)     # recent = measured occupancy since this decision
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
        return AhuCommand(**self.header(tick), controller=self.controller.name, room_ids=self.rooms,
                          valid_ticks=self.sc.decision_period_ticks, status=decision.status, note=note[:1000],
                          **values)

    def _diagnostics(self, tick: int, wall_s: float, cpu_s: float) -> tuple[str, Diagnostics]:
        detail = f"{self.controller.name} decision"
        extra = getattr(self.controller, "last_diagnostic_detail", "")
        if extra:
            detail = f"{detail}: {extra}"
        return (f"diag/{self.name}", Diagnostics(**self.header(tick),
                                                 wall_ms=max(wall_s, 0.0) * 1e3, cpu_ms=max(cpu_s, 0.0) * 1e3,
                                                 detail=detail[:500]))
