"""Schedule-based control (paper §3.1) and the original ThermalSim code's default schedule.

``paper``: HVAC on 09:00-18:00 local, off otherwise; u = 15 degC (summer) / 20 degC (winter),
r = 0.8, v = 0.236 m^3/s into each room (the paper's v is per room, DESIGN.md §2). Off means
zero flow (no AHU power). DESIGN.md §7.3: as specified it cannot meet either comfort band.

``original``: the original code's default - 24 h at u = 30 degC, 0.05 m^3/s per zone
(split equally between the zone's rooms), r = 0.8.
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


@dataclass
class ScheduleController:
    """Fixed-time, fixed-value control with no feedback."""

    context: ControllerContext
    variant: str = "paper"
    name: str = "schedule"

    def __post_init__(self) -> None:
        if self.variant not in ("paper", "original"):
            raise ValueError(f"schedule variant must be 'paper' or 'original', got {self.variant!r}")
        if self.variant == "original":
            self.name = "schedule-original"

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
        return Decision(u, PAPER_RECIRC, np.zeros(b.n_rooms), note="schedule off")
