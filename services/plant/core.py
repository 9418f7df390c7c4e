"""Plant core: integrates the rooms and computes AHU power, one 30-s tick at a time.

Tick k: ``release(k)`` publishes the state at t_k (plant/rooms); ``step(k)`` waits for the
tick-k actual occupancy, outdoor temperature, SPOT commands (if SPOT runs) and - on decision
ticks - the controller's command, then integrates [t_k, t_k+30 s) and publishes what the AHU
did and its power (plant/ahu). Commands are clipped to the equipment limits and the clip is
reported (BOPTEST's convention), never silently applied.
"""
from __future__ import annotations

import numpy as np

from thermalsim.physics.power import ahu_power, mixed_air_temperature
from thermalsim.physics.thermal import RoomState, euler_stability_limit_s, single_region_step, two_region_step
from thermalsim.protocols import AhuCommand, AhuState, RoomStates
from thermalsim.runtime.core import Outbound, ServiceCore
from thermalsim.scenario import TICK_S, TICKS_PER_DAY, Scenario


class PlantCore(ServiceCore):
    name = "plant"
    role = "plant"

    def __init__(self, scenario: Scenario, run_id: str):
        super().__init__()
        self.sc = scenario
        self.run_id = run_id
        b = scenario.building
        self.building = b
        self.params = b.stacked_params()
        self.ahu_params = b.ahu_params
        self.rooms = b.room_ids
        self.subscriptions = ("occupancy/actual", "weather/actual", "control/ahu", "spot/*/command")
        max_room_flow = max(z.max_flow_m3_s for z in b.zones)
        limit = euler_stability_limit_s(b.ahu_params, max_room_flow)
        if TICK_S > limit:
            raise ValueError(f"forward Euler at {TICK_S} s is not stable for this building (limit {limit:.0f} s)")
        self.state = self._initial_state()
        self.command: AhuCommand | None = None
        self.command_until = -1

    def _initial_state(self) -> RoomState:
        return RoomState.uniform(len(self.rooms), self.sc.initial_temp_c)

    # -- protocol ------------------------------------------------------------------------------
    def required(self, tick: int) -> list[str]:
        req = ["occupancy/actual", "weather/actual"]
        if tick % self.sc.decision_period_ticks == 0:
            req.append("control/ahu")
        if self.sc.spot_enabled:
            req.extend(f"spot/{r}/command" for r in self.rooms)
        return req

    def release(self, tick: int) -> list[Outbound]:
        if self.sc.reset_daily and tick > 0 and tick % TICKS_PER_DAY == 0:
            # each simulated day starts at 00:00 with every region at the initial temperature
            self.state = self._initial_state()
        s = self.state
        msg = RoomStates(
            run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name, room_ids=self.rooms,
            t_oc_c=tuple(map(float, s.t_oc_c)), t_un_c=tuple(map(float, s.t_un_c)),
            t_base_c=tuple(map(float, s.t_base_c)), delta_k=tuple(map(float, s.delta_k)),
            t_return_c=float(np.mean(s.t_un_c)), model=self.sc.plant_model,
        )
        return [("plant/rooms", msg)]

    def _clip(self, cmd: AhuCommand) -> tuple[float, float, np.ndarray, list[str]]:
        b = self.building
        notes: list[str] = []
        u = cmd.supply_temp_c
        if not b.ahu.supply_temp_min_c <= u <= b.ahu.supply_temp_max_c:
            notes.append(f"supply_temp_c {u:.3f}->[{b.ahu.supply_temp_min_c},{b.ahu.supply_temp_max_c}]")
            u = float(np.clip(u, b.ahu.supply_temp_min_c, b.ahu.supply_temp_max_c))
        r = cmd.recirc_fraction
        if not b.ahu.recirc_min <= r <= b.ahu.recirc_max:
            notes.append(f"recirc_fraction {r:.3f}->[{b.ahu.recirc_min},{b.ahu.recirc_max}]")
            r = float(np.clip(r, b.ahu.recirc_min, b.ahu.recirc_max))
        if tuple(cmd.room_ids) != self.rooms:
            raise ValueError(f"control/ahu room_ids {cmd.room_ids} do not match the building {self.rooms}")
        flows = np.array(cmd.room_flow_m3_s, dtype=float)
        for z in b.zones:
            idx = [self.rooms.index(rid) for rid in z.room_ids]
            zone_total = flows[idx].sum()
            if zone_total > z.max_flow_m3_s + 1e-9:
                notes.append(f"zone {z.id} flow {zone_total:.3f}->{z.max_flow_m3_s}")
                flows[idx] *= z.max_flow_m3_s / zone_total
            if z.damper == "equal-split" and np.ptp(flows[idx]) > 1e-12:
                notes.append(f"zone {z.id} equal split")
                flows[idx] = flows[idx].mean()
        return u, r, flows, notes

    def step(self, tick: int) -> list[Outbound]:
        occ_msg = self.inbox.get("occupancy/actual", tick)
        if tuple(occ_msg.room_ids) != self.rooms:
            raise ValueError(f"occupancy/actual room_ids {occ_msg.room_ids} do not match the building {self.rooms}")
        occupied = np.array(occ_msg.occupied, dtype=float)
        t_out = self.inbox.get("weather/actual", tick).t_out_c
        if tick % self.sc.decision_period_ticks == 0:
            self.command = self.inbox.get("control/ahu", tick)
            self.command_until = tick + self.command.valid_ticks
        if self.command is None or tick >= self.command_until:
            raise RuntimeError(f"tick {tick}: no valid controller command (last valid until {self.command_until})")
        u, r, flows, clipped = self._clip(self.command)
        if self.sc.spot_enabled:
            spots = [self.inbox.get(f"spot/{rid}/command", tick) for rid in self.rooms]
            heater = np.array([s.heater_duty for s in spots], dtype=float)
        else:
            heater = np.zeros(len(self.rooms))
        s = self.state
        t_return = float(np.mean(s.t_un_c))
        if self.sc.plant_model == "single-region":
            t_next = single_region_step(s.t_base_c, supply_temp_c=u, room_flow_m3_s=flows, t_out_c=t_out,
                                        occupied=occupied, tau_s=TICK_S, params=self.params)
            new_state = RoomState(t_base_c=t_next, delta_k=np.zeros_like(t_next), t_un_c=t_next.copy())
        else:
            form = "literal" if self.sc.plant_model == "two-region-literal" else "conserving"
            new_state = two_region_step(s, supply_temp_c=u, room_flow_m3_s=flows, t_out_c=t_out, occupied=occupied,
                                        heater_duty=heater, tau_s=TICK_S, params=self.params, form=form)
        total_flow = float(flows.sum())
        t_mx = float(mixed_air_temperature(t_return, t_out, r))
        p = ahu_power(total_flow_m3_s=total_flow, supply_temp_c=u, t_mixed_c=t_mx,
                      heater_duty_sum=0.0, params=self.ahu_params)
        spot_kw = float(np.sum(self.params.q_he_kw * heater))
        self.state = new_state
        msg = AhuState(
            run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name,
            supply_temp_c=u, recirc_fraction=r, room_flow_m3_s=tuple(map(float, flows)),
            total_flow_m3_s=total_flow, t_out_c=float(t_out), t_mixed_c=t_mx, t_coil_c=p.t_coil_c,
            heating_kw=p.heating_kw, cooling_kw=p.cooling_kw, fan_kw=p.fan_kw, spot_heater_kw=spot_kw,
            power_kw=p.heating_kw + p.cooling_kw + p.fan_kw + spot_kw, clipped="; ".join(clipped),
        )
        return [("plant/ahu", msg)]
