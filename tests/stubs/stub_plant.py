"""A trivial plant used only by tests/test_declarations.py: it implements the plant's
declaration (same inputs and outputs, thermalsim.services.plant.core) with a different model
- every room relaxes towards the supply temperature at a fixed rate, the AHU reports only fan
power - to show that a service can be replaced by a row of the services table alone."""
from __future__ import annotations

import numpy as np

from thermalsim.protocols import AhuState, PlantState, RoomStates
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore, TickInputs
from thermalsim.runtime.declare import ServiceSpec
from thermalsim.services.plant.core import PlantCore

RELAX_PER_TICK = 0.01     # fraction of (u - T) closed per 30-s tick while air flows


class StubPlantCore(ServiceCore):
    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        return PlantCore.declare(ctx)          # the same declaration: nothing else changes

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        super().__init__(ctx, spec)
        self.rooms = ctx.scenario.rooms
        self.t_c = np.full(len(self.rooms), 21.0)
        self.u_c = 21.0
        self.flows = np.zeros(len(self.rooms))

    def release(self, tick: int) -> list[Outbound]:
        hdr = self.header(tick)
        t = tuple(self.t_c.tolist())
        return [("plant/rooms", RoomStates(**hdr, room_ids=self.rooms, t_oc_c=t, t_un_c=t,
                                           t_return_c=float(self.t_c.mean()))),
                ("plant/state", PlantState(**hdr, room_ids=self.rooms, t_base_c=t, delta_k=(0.0,) * len(t),
                                           model="single-region"))]

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        if inputs.has("control/ahu"):
            cmd = inputs.get("control/ahu")
            self.u_c, self.flows = cmd.supply_temp_c, np.array(cmd.room_flow_m3_s)
        t_out = inputs.get("weather/actual").t_out_c
        self.t_c = self.t_c + RELAX_PER_TICK * np.where(self.flows > 0, self.u_c - self.t_c, 0.0)
        v = float(self.flows.sum())
        fan = 0.094 * v * v
        return [("plant/ahu", AhuState(
            **self.header(tick), supply_temp_c=self.u_c, recirc_fraction=0.8, room_flow_m3_s=tuple(self.flows.tolist()),
            total_flow_m3_s=v, t_out_c=t_out, t_mixed_c=t_out, t_coil_c=t_out, heating_kw=0.0, cooling_kw=0.0,
            fan_kw=fan, spot_heater_kw=0.0, power_kw=fan, clipped=""))]
