"""Plant core: the simulated building, one 30-s tick at a time (thermalsim.physics.plant).

Tick k: ``release(k)`` publishes what the sensors read at t_k (``plant/rooms``: room-air,
desk and return-air temperatures) and the model's internal state (``plant/state``, for the
record only); ``step(k)`` waits for the tick-k actual occupancy, outdoor temperature, SPOT
commands (if SPOT runs) and - on decision ticks - the controller's command, integrates
[t_k, t_k + 30 s) with the plant kernel (``PlantKernel``) and publishes what the AHU did and its power
(``plant/ahu``). Commands are clipped to the equipment limits and the clip is reported
(BOPTEST's convention), never silently applied. A controller's command holds for its
``valid_ticks``.

A BMS adapter in the plant's place declares the same inputs and outputs except
``plant/state`` (a real building has no model state to report).
"""
from __future__ import annotations

import operator

import numpy as np

from thermalsim.physics.plant import (
    IDLE_RECIRC_FRACTION, IDLE_ROOM_FLOW_M3_S, IDLE_SUPPLY_TEMP_C, PlantKernel, clip_command, return_air_temperature_c,
)
from thermalsim.physics.thermal import RoomState, euler_stability_limit_s
from thermalsim.protocols import AhuCommand, AhuState, OccupancyActual, PlantState, RoomStates, SpotCommand, WeatherActual
from thermalsim.protocols.codec import message_builder
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore, TickInputs
from thermalsim.runtime.declare import EVERY_TICK, Every, Input, Output, ServiceSpec, service_spec
from thermalsim.scenario import TICK_S, TICKS_PER_DAY, Scenario


def plant_inputs(ctx: ServiceContext) -> tuple[Input, ...]:
    """What a plant (simulated or real) acts on: shared by every implementation of the role."""
    sc = ctx.scenario
    inputs = [
        Input("occupancy/actual", OccupancyActual, EVERY_TICK, description="occupant heat O over the tick"),
        Input("weather/actual", WeatherActual, EVERY_TICK, description="outdoor temperature over the tick"),
        command_input(sc),
    ]
    if sc.spot_enabled:
        inputs += [Input(f"spot/{r}/command", SpotCommand, EVERY_TICK, description="heater duty over the tick")
                   for r in sc.rooms]
    return tuple(inputs)


def command_input(sc: Scenario) -> Input:
    """The controller's command: at decision ticks, or ``plant.command_delay_ticks`` d later (the
    command of tick k acts from tick k + d, a transport delay; before the first one acts the
    equipment is idle, ``thermalsim.physics.plant.IDLE_*``)."""
    d = sc.command_delay_ticks
    return Input("control/ahu", AhuCommand, Every(sc.decision_period_ticks, d), lag_ticks=d,
                 description="u, r and flows, held for valid_ticks" + (f" (acting {d} tick(s) after the decision)"
                                                                        if d else ""))


def command_due(sc: "Scenario", tick: int) -> bool:
    """True at the ticks a (delayed) command starts to act."""
    d = sc.command_delay_ticks
    return tick >= d and tick % sc.decision_period_ticks == d


def plant_outputs() -> tuple[Output, ...]:
    """The measurements and AHU report every plant publishes."""
    return (
        Output("plant/rooms", RoomStates, EVERY_TICK, phase="release",
               description="sensor readings at t_k (depend on ticks < k only: the cycle break)"),
        Output("plant/ahu", AhuState, EVERY_TICK, phase="step", description="what the AHU did over the tick, power"),
    )


class PlantCore(ServiceCore):
    """The simulated building (see the module docstring)."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        return service_spec(ctx.name, "plant", inputs=plant_inputs(ctx), description="simulated building", outputs=(
            *plant_outputs(),
            Output("plant/state", PlantState, EVERY_TICK, phase="release",
                   description="model state at t_k (T_base, Delta): recorded, read by no controller"),
        ))

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        super().__init__(ctx, spec)
        sc = ctx.scenario
        self.sc = sc
        b = sc.building
        self.building = b
        self.params = b.stacked_params()
        self.ahu_params = b.ahu_params
        self.rooms = b.room_ids
        max_room_flow = max(z.max_flow_m3_s for z in b.zones)
        limit = euler_stability_limit_s(b.ahu_params, max_room_flow)
        if TICK_S > limit:
            raise ValueError(f"forward Euler at {TICK_S} s is not stable for this building (limit {limit:.0f} s)")
        self.kernel = PlantKernel(model=sc.plant_model, tau_s=TICK_S, room_params=self.params,
                                  ahu_params=self.ahu_params, n_rooms=len(self.rooms))
        # the state at t_k as Python floats in room order: T_base [degC], Delta [K], T_un [degC]
        # (``state`` gives it as a RoomState)
        self._t_base, self._delta, self._t_un = self._initial_state()
        self.command: AhuCommand | None = None
        self.command_until = -1
        self.applied: tuple[float, float, np.ndarray, list[str]] = (0.0, 0.0, np.zeros(len(self.rooms)), [])
        self.spot_topics = tuple(f"spot/{r}/command" for r in self.rooms) if sc.spot_enabled else ()
        self.no_heater = [0.0] * len(self.rooms)
        # what a command puts on the wire, formed once per command (it holds for valid_ticks)
        self._applied_flows: tuple[np.ndarray | None, tuple[float, ...], str] = (None, (), "")
        self._flow_list: list[float] = []
        # the per-tick messages' constructors, without a setattr per field
        self._rooms_msg = message_builder(RoomStates)
        self._state_msg = message_builder(PlantState)
        self._ahu_msg = message_builder(AhuState)
        # read per tick: the command's delay and period [ticks] (``command_due``), the model's name
        self._delay, self._period = sc.command_delay_ticks, sc.decision_period_ticks
        self._model = sc.plant_model
        self._heater_duty = operator.attrgetter("heater_duty")

    def _initial_state(self) -> tuple[list[float], list[float], list[float]]:
        """Every region at the scenario's initial temperature (``RoomState.uniform``) as lists."""
        s = RoomState.uniform(len(self.rooms), self.sc.initial_temp_c)
        return s.t_base_c.tolist(), s.delta_k.tolist(), s.t_un_c.tolist()

    @property
    def state(self) -> RoomState:
        """The plant's state at the current tick's start."""
        return RoomState(t_base_c=np.array(self._t_base), delta_k=np.array(self._delta), t_un_c=np.array(self._t_un))

    def release(self, tick: int) -> list[Outbound]:
        if self.sc.reset_daily and tick > 0 and tick % TICKS_PER_DAY == 0:
            # each simulated day starts at 00:00 with every region at the initial temperature
            self._t_base, self._delta, self._t_un = self._initial_state()
        t_un = self._t_un
        run_id, source, t_s = self.run_id, self.name, tick * TICK_S
        # what ``measure`` reads, on the lists: T_oc = T_base + Delta (Eq. 6, numpy's addition
        # element by element), the return air the mean of T_un
        t_oc = tuple([b + d for b, d in zip(self._t_base, self._delta)])
        return [
            ("plant/rooms", self._rooms_msg(run_id=run_id, tick=tick, sim_time_s=t_s, source=source,
                                            room_ids=self.rooms, t_oc_c=t_oc, t_un_c=tuple(t_un),
                                            t_return_c=return_air_temperature_c(t_un))),
            ("plant/state", self._state_msg(run_id=run_id, tick=tick, sim_time_s=t_s, source=source,
                                            room_ids=self.rooms, t_base_c=tuple(self._t_base),
                                            delta_k=tuple(self._delta), model=self._model)),
        ]

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        occ_msg = inputs.get("occupancy/actual")
        if occ_msg.room_ids != self.rooms:
            raise ValueError(f"occupancy/actual room_ids {occ_msg.room_ids} do not match the building {self.rooms}")
        delay = self._delay
        if tick >= delay and tick % self._period == delay:          # command_due(self.sc, tick)
            cmd = inputs.get("control/ahu", lag=delay)
            if cmd.room_ids != self.rooms:
                raise ValueError(f"control/ahu room_ids {cmd.room_ids} do not match the building {self.rooms}")
            self.command = cmd
            self.command_until = tick + cmd.valid_ticks
            # the equipment limits, applied once per command (it holds for valid_ticks)
            self.applied = clip_command(self.building, cmd.supply_temp_c, cmd.recirc_fraction,
                                        np.asarray(cmd.room_flow_m3_s, dtype=float))
        if self.command is None and tick < delay:
            # the first command has not acted yet (plant.command_delay_ticks): the equipment is idle
            self.applied = (IDLE_SUPPLY_TEMP_C, IDLE_RECIRC_FRACTION, np.full(len(self.rooms), IDLE_ROOM_FLOW_M3_S), [])
        elif self.command is None or tick >= self.command_until:
            raise RuntimeError(f"tick {tick}: no valid controller command (last valid until {self.command_until})")
        u, r, flows, clipped = self.applied
        if self._applied_flows[0] is not flows:
            self._applied_flows = (flows, tuple(flows.tolist()), "; ".join(clipped))
            self._flow_list = flows.tolist()
        _, flow_values, clip_note = self._applied_flows
        heater = list(map(self._heater_duty, inputs.get_each(self.spot_topics))) if self.spot_topics else \
            self.no_heater
        t_out = inputs.get("weather/actual").t_out_c
        self._t_base, self._delta, self._t_un, p, total_flow = self.kernel.step_values(
            self._t_base, self._delta, self._t_un, supply_temp_c=u, recirc_fraction=r,
            room_flow_m3_s=self._flow_list, t_out_c=t_out, occupied=occ_msg.occupied, heater_duty=heater)
        return [("plant/ahu", self._ahu_msg(
            run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name, supply_temp_c=u,
            recirc_fraction=r, room_flow_m3_s=flow_values,
            total_flow_m3_s=total_flow, t_out_c=float(t_out), t_mixed_c=p.t_mixed_c, t_coil_c=p.t_coil_c,
            heating_kw=p.heating_kw, cooling_kw=p.cooling_kw, fan_kw=p.fan_kw, spot_heater_kw=p.spot_heater_kw,
            power_kw=p.total_kw, clipped=clip_note,
        ))]
