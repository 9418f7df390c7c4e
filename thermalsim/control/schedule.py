"""Schedule-based control (paper §3.1) and the original ThermalSim code's default schedule.

``paper``: HVAC on 09:00-18:00 local, off otherwise; u = 15 degC (summer) / 20 degC (winter),
r = 0.8, v = 0.236 m^3/s into each room (the paper's v is per room, paper §3.1). Off means
zero flow (no AHU power). docs/pitfalls.md §3: as specified it cannot meet either comfort band.

``original``: the original code's default - 24 h at u = 30 degC, 0.05 m^3/s per zone
(split equally between the zone's rooms), r = 0.8.

``setback``: the paper's schedule during 09-18 h, and outside those hours the set-back the
paper's introduction describes ("a set back temperature during non-working hours"): the rooms
are held inside the room limits (18..28 degC, docs/pitfalls.md) with a margin of 0.5 K by a
proportional flow at u = 30 degC (heating) or 15 degC (cooling), zero flow otherwise. This is
the schedule that respects the same limits the MPC must respect, for a fair energy comparison.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation

PAPER_SUPPLY_TEMP_C = {"summer": 15.0, "winter": 20.0}
PAPER_ROOM_FLOW_M3_S = 0.236
PAPER_RECIRC = 0.8
PAPER_ON_HOURS = (9, 18)          # [on, off) local clock hours

ORIGINAL_SUPPLY_TEMP_C = 30.0
ORIGINAL_ZONE_FLOW_M3_S = 0.05
ORIGINAL_RECIRC = 0.8

SETBACK_MARGIN_K = 0.5
SETBACK_GAIN_M3_S_PER_K = 0.2
SETBACK_SUPPLY_TEMP_C = {"heat": 30.0, "cool": 15.0}


@dataclass
class ScheduleController:
    """Fixed-time, fixed-value control with no feedback."""

    context: ControllerContext
    variant: str = "paper"
    name: str = "schedule"

    def __post_init__(self) -> None:
        if self.variant not in ("paper", "original", "setback"):
            raise ValueError(f"schedule variant must be 'paper', 'original' or 'setback', got {self.variant!r}")
        if self.variant != "paper":
            self.name = f"schedule-{self.variant}"

    def decide(self, obs: Observation) -> Decision:
        b = self.context.building
        if self.variant == "original":
            flows = b.room_flows_from_zone_flows(np.full(len(b.zones), ORIGINAL_ZONE_FLOW_M3_S))
            return Decision(ORIGINAL_SUPPLY_TEMP_C, ORIGINAL_RECIRC, flows, note="original-code schedule: 24 h on")
        on_h, off_h = PAPER_ON_HOURS
        hour = obs.local_time.hour + obs.local_time.minute / 60.0
        u = PAPER_SUPPLY_TEMP_C[self.context.season]
        if on_h <= hour < off_h:
            return Decision(u, PAPER_RECIRC, np.full(b.n_rooms, PAPER_ROOM_FLOW_M3_S), note="schedule on (09-18)")
        if self.variant == "setback":
            return self._setback(obs)
        return Decision(u, PAPER_RECIRC, np.zeros(b.n_rooms), note="schedule off")

    def _setback(self, obs: Observation) -> Decision:
        b = self.context.building
        t = np.minimum(obs.t_un_c, obs.t_oc_c)
        t_hot = np.maximum(obs.t_un_c, obs.t_oc_c)
        low = b.room_temp_min_c + SETBACK_MARGIN_K
        high = b.room_temp_max_c - SETBACK_MARGIN_K
        need_heat = np.maximum(low - t, 0.0)
        need_cool = np.maximum(t_hot - high, 0.0)
        mode = "heat" if need_heat.sum() >= need_cool.sum() else "cool"
        need = need_heat if mode == "heat" else need_cool
        flows = np.zeros(b.n_rooms)
        for z in b.zones:
            idx = [b.room_ids.index(r) for r in z.room_ids]
            worst = float(need[idx].max())
            if worst > 0:
                v = min(z.min_flow_occupied_m3_s + SETBACK_GAIN_M3_S_PER_K * worst * len(idx), z.max_flow_m3_s)
                flows[idx] = v / len(idx)
        if not flows.any():
            return Decision(PAPER_SUPPLY_TEMP_C[self.context.season], PAPER_RECIRC, flows, note="setback: idle")
        return Decision(SETBACK_SUPPLY_TEMP_C[mode], PAPER_RECIRC, flows,
                        note=f"setback {mode}: holding {low:.1f}..{high:.1f} degC")
