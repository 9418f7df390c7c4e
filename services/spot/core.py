"""SPOT agent core: reacts every 30 s to its room's ACTUAL occupancy and measured state.

Rule (documented in docs/spot.md; the paper gives none beyond "reacts to occupancy"):

* room empty -> off.
* fan (summer): if the still-air PMV exceeds the upper bound minus a margin, choose the
  smallest air speed whose cooling effect P2 v - P3 v^2 brings PMV to that target (exact
  inverse on the monotone branch, v <= P2/(2 P3) ~ 1.21 m/s); else off.
* heater (winter): duty = clip(S_ss + K_p (T_set - T_oc), 0, 1), where T_set is the lower band
  edge plus a margin and S_ss = (alpha_in (T_set - T_un) - Q_oc) / Q_he is the duty whose
  steady occupied-region offset (Eq. 5 at rest) reaches T_set; K_p = 3 per K adds a boost
  while T_oc is below target (the heater acts through C_oc/alpha_in ~ 23 min).

Margins: 0.25 K (the PMV equivalent P1 * 0.25 for the fan) so the device does not ride the edge.
"""
from __future__ import annotations

import math

import numpy as np

from thermalsim.physics.comfort import (FAN_MAX_EFFECT_PMV, FAN_MAX_USEFUL_M_S, P1, P2, P3, P4, fan_speed_for_effect,
                                        linear_pmv)
from thermalsim.protocols import OccupancyActual, RoomStates, SpotCommand
from thermalsim.protocols.codec import message_builder
from thermalsim.runtime.core import TICK_S, Outbound, ServiceContext, ServiceCore, TickInputs
from thermalsim.runtime.declare import EVERY_TICK, Input, Output, ServiceSpec, service_spec

SPOT_MARGIN_K = 0.25
HEATER_GAIN_PER_K = 3.0


def fan_speed(t_oc_c: float, pmv_high: float, margin_k: float = SPOT_MARGIN_K) -> float:
    """Fan air speed [m/s] that brings the linear PMV (Eq. 11) down to pmv_high - P1*margin."""
    pmv0 = float(linear_pmv(t_oc_c, 0.0))
    target = pmv_high - P1 * margin_k
    if pmv0 <= target:
        return 0.0
    return min(float(fan_speed_for_effect(pmv0 - target)), FAN_MAX_USEFUL_M_S)


def fan_speed_value(t_oc_c: float, pmv_high: float, margin_k: float = SPOT_MARGIN_K) -> float:
    """``fan_speed`` on Python floats, bit for bit (the agent's per-tick form): the same IEEE
    operations in the same order as Eq. 11's still-air PMV, ``fan_speed_for_effect``'s clip,
    discriminant and root (``np.clip`` replaces a value only when it is strictly beyond a
    bound, so NaN and -0.0 pass; ``np.maximum(d, 0.0)`` keeps NaN and turns -0.0 into 0.0;
    ``math.sqrt`` and ``np.sqrt`` are both the correctly rounded square root) - without
    numpy's dispatch on 0-d arrays (test_controllers_spot.py holds the two equal)."""
    v = 0.0
    pmv0 = P1 * t_oc_c - P2 * v + P3 * v * v - P4
    target = pmv_high - P1 * margin_k
    if pmv0 <= target:
        return 0.0
    w = pmv0 - target
    w = 0.0 if w < 0.0 else w
    w = FAN_MAX_EFFECT_PMV if w > FAN_MAX_EFFECT_PMV else w
    disc = P2 * P2 - 4.0 * P3 * w
    disc = disc if disc > 0.0 or disc != disc else 0.0
    return min((P2 - math.sqrt(disc)) / (2.0 * P3), FAN_MAX_USEFUL_M_S)


def heater_duty(t_oc_c: float, t_un_c: float, t_low_c: float, *, alpha_in_kw_k: float, q_oc_kw: float,
                q_he_kw: float, margin_k: float = SPOT_MARGIN_K, gain_per_k: float = HEATER_GAIN_PER_K) -> float:
    """Heater duty [0..1] for an occupied room (see module docstring)."""
    t_set = t_low_c + margin_k
    s_ss = (alpha_in_kw_k * (t_set - t_un_c) - q_oc_kw) / q_he_kw
    return clip_unit(float(s_ss + gain_per_k * (t_set - t_oc_c)))


def clip_unit(x: float) -> float:
    """``float(np.clip(x, 0.0, 1.0))`` for one float, bit for bit, without numpy's dispatch:
    a bound replaces x only when x is strictly beyond it (so NaN and -0.0 pass unchanged)."""
    x = 0.0 if x < 0.0 else x
    return 1.0 if x > 1.0 else x


class SpotCore(ServiceCore):
    """One room's SPOT agent (see the module docstring); one service per room."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        room = ctx.room
        if room is None or room not in ctx.scenario.rooms:
            raise ValueError(f"{ctx.name}: room {room!r} is not in building {ctx.scenario.building.name} "
                             f"({ctx.scenario.rooms}); a SPOT row needs for_each = \"room\"")
        return service_spec(ctx.name, "spot", description=f"SPOT agent of {room}", inputs=(
            Input("plant/rooms", RoomStates, EVERY_TICK, description="the room's desk and air temperature at t_k"),
            Input("occupancy/actual", OccupancyActual, EVERY_TICK, description="is the occupant there (tick k)"),
        ), outputs=(
            Output(f"spot/{room}/command", SpotCommand, EVERY_TICK, phase="step",
                   description="fan speed and heater duty over the tick"),
        ))

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        super().__init__(ctx, spec)
        scenario = ctx.scenario
        assert ctx.room is not None          # checked by declare
        self.room_id = ctx.room
        self.index = scenario.rooms.index(self.room_id)
        self.topic = f"spot/{self.room_id}/command"
        self.params = scenario.building.room_params[self.index]
        self.band = scenario.comfort_band
        self.mode = scenario.spot_mode
        self._command = message_builder(SpotCommand)     # SpotCommand(...), without a setattr per field
        p = self.params
        self._t_low_c = self.band.t_low_c
        self._pmv_high = self.band.pmv_high             # [-] the band's upper PMV, formed once
        self._heater_params = (p.alpha_in_kw_k, p.q_oc_kw, p.q_he_kw)     # [kW/K, kW, kW]

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        i = self.index
        fan, duty, mode = 0.0, 0.0, "off"
        if inputs.get("occupancy/actual").occupied[i]:      # an empty room: off, its readings unused
            rooms = inputs.get("plant/rooms")
            if self.mode == "fan":
                fan = fan_speed_value(rooms.t_oc_c[i], self._pmv_high)
                mode = "fan" if fan > 0 else "off"
            elif self.mode == "heater":
                a_in, q_oc, q_he = self._heater_params
                duty = heater_duty(rooms.t_oc_c[i], rooms.t_un_c[i], self._t_low_c, alpha_in_kw_k=a_in,
                                   q_oc_kw=q_oc, q_he_kw=q_he)
                mode = "heater" if duty > 0 else "off"
        # SpotCommand's fields in definition order: run_id, tick, sim_time_s, source, room_id,
        # fan_speed_m_s, heater_duty, mode (positional: five agents a tick)
        msg = self._command(self.run_id, tick, tick * TICK_S, self.name, self.room_id, fan, duty, mode)
        return [(self.topic, msg)]
