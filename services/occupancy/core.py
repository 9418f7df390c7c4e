"""Occupancy core: actual occupancy (every tick) and the MPC's predicted occupancy (every
decision period) for each room.

Real weekday strings of the pool are assigned to the rooms deterministically from the
scenario seed (``occupancy.actuals = "real"``: any real weekday; ``"eligible"``: only those
with 15 candidate predictions at every paper error level 5-20 %, so that every level and the
0 % reference run share the same actual days - what a robustness campaign needs); the prediction is the actual string at 0 % error, else the paper's erroneous
string at ``error_pct`` (pattern ``pattern`` of 15), picked from the error matrix
(thermalsim.occupancy.injector). The forecast uses the paper's 10-minute rule: an interval
is unoccupied only if all its 30-s samples are. Every pick is logged with its achieved error.
"""
from __future__ import annotations

import logging
from typing import Any

from thermalsim.protocols import OccupancyActual, OccupancyDayPlan, OccupancyForecast
from thermalsim.protocols.codec import message_builder
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore
from thermalsim.runtime.declare import EVERY_TICK, Every, Output, ServiceSpec, service_spec
from thermalsim.scenario import TICK_S, TICKS_PER_DAY

log = logging.getLogger(__name__)


def _ints(bits: Any) -> list[int]:
    """A 0/1 string as Python ints (``tolist`` of an integer array: what ``int(x)`` per element gives)."""
    if bits.dtype.kind not in "iu":
        raise TypeError(f"occupancy bits must be an integer array, got {bits.dtype}")
    return bits.tolist()


class OccupancyCore(ServiceCore):
    """A source: no inputs; the coordinator's grant alone paces it."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        sc = ctx.scenario
        return service_spec(ctx.name, "occupancy", description="actual and predicted occupancy per room", outputs=(
            Output("occupancy/actual", OccupancyActual, EVERY_TICK, phase="release",
                   description="actual occupancy over [t_k, t_k + 30 s)"),
            Output("occupancy/forecast", OccupancyForecast, Every(sc.decision_period_ticks), phase="release",
                   description="predicted occupancy per 10-min interval (with the injected error)"),
            Output("occupancy/day-plan", OccupancyDayPlan, Every(TICKS_PER_DAY), phase="release",
                   description="the day's predicted 30-s strings and their sources"),
        ))

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        # the occupancy package is imported when a core is built, not to declare one
        from thermalsim.cache import cache_dir
        from thermalsim.occupancy.injector import OccupancyInjector
        from thermalsim.occupancy.setup import PROCESS_POOL_MEMO, scenario_assignment, scenario_pool

        super().__init__(ctx, spec)
        scenario = ctx.scenario
        self.sc = scenario
        self.rooms = scenario.rooms
        # pool, actual strings and predictions: thermalsim/occupancy/setup.py (docs/occupancy.md §6)
        pool = scenario_pool(scenario, cache_dir=cache_dir(), memo=PROCESS_POOL_MEMO)
        log.info("occupancy pool: %s", pool.describe())
        self.assignment = scenario_assignment(scenario, pool)
        self.injector = OccupancyInjector.from_assignment(self.assignment)
        for pick in self.assignment.picks:
            log.info("occupancy pick: %s", pick)
        self.horizon = scenario.horizon_steps
        self.period = scenario.decision_period_ticks
        # what ``injector.actual_at(k)`` gives, in room order, for every tick of its data, as the
        # tuple of Python ints OccupancyActual carries: formed once, not per tick
        from thermalsim.occupancy.strings import as_bits

        columns = [as_bits(self.assignment.actual[r], name=f"actual[{r!r}]").tolist() for r in self.rooms]
        self._occupied_at: list[tuple[int, ...]] = list(zip(*columns))
        self._actual_msg = message_builder(OccupancyActual)     # OccupancyActual(...), without a setattr per field

    def day_plan(self, day: int, hdr: dict[str, Any]) -> OccupancyDayPlan:
        picks = {p.room: p for p in self.assignment.picks if p.day == day}
        sl = slice(day * TICKS_PER_DAY, (day + 1) * TICKS_PER_DAY)
        return OccupancyDayPlan(
            **hdr, day=day, room_ids=self.rooms,
            predicted=tuple(tuple(_ints(self.assignment.predicted[r][sl])) for r in self.rooms),
            actual_source=tuple(f"{picks[r].actual_source} {picks[r].actual_date}" for r in self.rooms),
            predicted_source=tuple(picks[r].predicted_source for r in self.rooms),
            target_error_pct=float(self.sc.occupancy_error_pct),
            achieved_error_pct=tuple(float(picks[r].achieved_error_pct) for r in self.rooms),
        )

    def release(self, tick: int) -> list[Outbound]:
        if not 0 <= tick < len(self._occupied_at):
            self.injector.actual_at(tick)          # raises the injector's error naming the data's ticks
        out: list[Outbound] = [("occupancy/actual", self._actual_msg(
            run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name, room_ids=self.rooms,
            occupied=self._occupied_at[tick]))]
        if tick % TICKS_PER_DAY == 0 or tick % self.period == 0:
            hdr = self.header(tick)
        if tick % TICKS_PER_DAY == 0:
            out.append(("occupancy/day-plan", self.day_plan(tick // TICKS_PER_DAY, hdr)))
        if tick % self.period == 0:
            fc = self.injector.forecast_at(tick, self.horizon)
            out.append(("occupancy/forecast", OccupancyForecast(
                **hdr, step_s=self.period * TICK_S, room_ids=self.rooms,
                occupied=tuple(tuple(_ints(fc[r])) for r in self.rooms),
                error_pct=float(self.sc.occupancy_error_pct),
                pattern=-1 if self.sc.occupancy_error_pct == 0 else int(self.sc.occupancy_pattern))))
        return out
