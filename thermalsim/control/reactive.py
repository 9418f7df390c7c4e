"""Reactive (occupancy-driven) control, after Ardakanian et al. (2016).

The VAV serves a room only while its *measured* occupancy says someone is there: a room is
"active" if it was measured occupied at any 30-s sample of the last decision period or is now
(a 10-min hold, like an occupancy sensor's time-out). Exact rule, every decision period:

* active room: flow into the room by a proportional rule on the measured occupied-region
  temperature T_oc against the middle of the comfort band,
      v = clip(v_min_room + k_v * |T_mid - T_oc|, v_min_room, v_max_room)
  when T_oc is on the side the AHU can correct (below the band middle in winter, above in
  summer), else v_min_room; v_min_room = zone minimum 0.236 m^3/s / n_r (docs/pitfalls.md).
* inactive room: zero flow (setback) unless its temperature is outside the setback limits
  18..28 degC (room limits, docs/pitfalls.md), then v_min_room towards the limit.
* supply temperature: heating value 30 degC in winter (the original code's value), cooling
  value 15 degC in summer (the paper's schedule value); r = 0.8 as the schedule.
* k_v = 0.2 m^3/s per K, v_max_room = zone maximum / n_r.

This is a documented choice: the paper gives no formula (it cites Ardakanian et al.), and the
brief asks for "only while occupied; otherwise minimum flow / setback".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation

REACTIVE_SUPPLY_TEMP_C = {"summer": 15.0, "winter": 30.0}
REACTIVE_RECIRC = 0.8
REACTIVE_GAIN_M3_S_PER_K = 0.2


@dataclass
class ReactiveController:
    context: ControllerContext
    name: str = "reactive"

    def decide(self, obs: Observation) -> Decision:
        b = self.context.building
        season = self.context.season
        n_per_zone = np.array([len(z.room_ids) for z in b.zones for _ in z.room_ids], dtype=float)
        vmin = np.array([z.min_flow_occupied_m3_s for z in b.zones for _ in z.room_ids]) / n_per_zone
        vmax = np.array([z.max_flow_m3_s for z in b.zones for _ in z.room_ids]) / n_per_zone
        mid = np.array([(c.t_low_c + c.t_high_c) / 2.0 for c in self.context.comfort])
        active = (np.asarray(obs.occupied_recent) > 0) | (np.asarray(obs.occupied_now) > 0)
        err = mid - obs.t_oc_c if season == "winter" else obs.t_oc_c - mid   # > 0: the AHU should act
        v_active = np.clip(vmin + REACTIVE_GAIN_M3_S_PER_K * np.maximum(err, 0.0), vmin, vmax)
        t_lim_low, t_lim_high = b.room_temp_min_c, b.room_temp_max_c
        protect = (obs.t_un_c < t_lim_low + 0.5) if season == "winter" else (obs.t_un_c > t_lim_high - 0.5)
        flows = np.where(active, v_active, np.where(protect, vmin, 0.0))
        # one VAV per zone with equal split: every room of a zone gets the zone mean
        out = flows.copy()
        for zi, z in enumerate(b.zones):
            if z.damper == "equal-split":
                idx = [b.room_ids.index(r) for r in z.room_ids]
                zone_total = flows[idx].sum()
                if active[idx].any():
                    zone_total = max(zone_total, z.min_flow_occupied_m3_s)
                out[idx] = zone_total / len(idx)
        note = f"active rooms: {int(active.sum())}/{b.n_rooms}"
        return Decision(REACTIVE_SUPPLY_TEMP_C[season], REACTIVE_RECIRC, out, note=note)
