"""The plant kernel: one pure function for one 30-s tick of the whole building.

``plant_tick(state, inputs, ...)`` integrates every room over [t_k, t_k + tau) with the
scenario's thermal model (Eq. 1, or Eqs. 4-7 in the conserving or literal form, see
``thermalsim.physics.thermal``) and returns the next state with the AHU's power over the tick
(Eq. 8 with the SPOT heaters). The plant service (services/plant), the in-process run and the
tests all call this one function, so there is one plant simulator in ThermalSim.

``clip_command`` applies the equipment limits to a controller command (BOPTEST's convention:
the clip is reported, never silent). ``measure`` is what the building's sensors report of a
state: the room-air temperature, the occupied-zone (desk) temperature, the return-air
temperature; the model's internal state (T_base, Delta) is not a measurement.

Units: temperatures [degC], flows [m^3/s], power [kW], tau [s].

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from thermalsim.building import Building
from thermalsim.physics.params import PhysicalParams
from thermalsim.physics.power import AhuPower, ahu_power, mixed_air_temperature
from thermalsim.physics.thermal import RoomState, TwoRegionForm, single_region_step, two_region_step

PlantModel = Literal["two-region-conserving", "two-region-literal", "single-region"]
PLANT_MODEL_NAMES: tuple[str, ...] = ("two-region-conserving", "two-region-literal", "single-region")


#: what the equipment does before any controller command has acted (a command delayed by
#: ``plant.command_delay_ticks``; a building's relinquish defaults): supply air at 20 degC,
#: recirculation 0.8, no flow - the HVAC is off [degC, -, m^3/s]
IDLE_SUPPLY_TEMP_C = 20.0
IDLE_RECIRC_FRACTION = 0.8
IDLE_ROOM_FLOW_M3_S = 0.0


@dataclass(frozen=True)
class PlantInputs:
    """What acts on the building over one tick [t_k, t_k + tau) (arrays in room order)."""

    supply_temp_c: float            # applied supply-air temperature u [degC]
    recirc_fraction: float          # applied recirculated fraction r [-]
    room_flow_m3_s: np.ndarray      # applied flow into each room v [m^3/s]
    t_out_c: float                  # outdoor temperature T_ex [degC]
    occupied: np.ndarray            # actual occupancy O [0/1]
    heater_duty: np.ndarray         # SPOT heater duty S_he [0..1]


@dataclass(frozen=True)
class PlantTick:
    """Result of one tick: the state at t_{k+1} and what the AHU did over the tick."""

    state: RoomState
    power: AhuPower                 # Eq. 8 terms [kW] (heater included), T_mx and T_cu [degC]
    total_flow_m3_s: float          # V = sum of the room flows [m^3/s]


@dataclass(frozen=True)
class Measurements:
    """What a building's sensors report of a state (room order)."""

    t_room_c: np.ndarray            # room-air temperature (the unoccupied region, T_un) [degC]
    t_desk_c: np.ndarray            # occupied-zone temperature at the desk (T_oc) [degC]
    t_return_c: float               # return-air temperature (mean room-air temperature) [degC]


def _mean(x: np.ndarray) -> float:
    """``np.mean`` of a 1-D float array - the same sum (``np.add.reduce``) and division by the
    count, bit for bit - without its per-call dispatch (a tick calls it twice)."""
    return float(np.add.reduce(x) / x.size)


def measure(state: RoomState) -> Measurements:
    """The sensor readings of a state. Return air is the mean room-air temperature (paper §2:
    T_return = mean unoccupied-region temperature, as in Eq. 8's mixing)."""
    return Measurements(t_room_c=state.t_un_c, t_desk_c=state.t_oc_c, t_return_c=_mean(state.t_un_c))


def plant_tick(state: RoomState, inputs: PlantInputs, *, model: str, tau_s: float, room_params: PhysicalParams,
               ahu_params: PhysicalParams) -> PlantTick:
    """One tick of the plant: next state (Eq. 1 or Eqs. 4-7) and AHU power (Eq. 8) [1].

    ``room_params`` holds one value per room in each field (``Building.stacked_params``);
    ``ahu_params`` the AHU-level constants. The power uses the state at t_k: the return air
    mixed with outdoor air, T_mx = r T_return + (1 - r) T_ex, and T_cu = min(u, T_mx). The
    single-region model (Eq. 1) has no occupied region: a running SPOT heater warms nothing
    there (Delta stays 0) but its power is still counted.
    """
    u, flows = inputs.supply_temp_c, inputs.room_flow_m3_s
    if model == "single-region":
        t_next = single_region_step(state.t_base_c, supply_temp_c=u, room_flow_m3_s=flows, t_out_c=inputs.t_out_c,
                                    occupied=inputs.occupied, tau_s=tau_s, params=room_params)
        new_state = RoomState(t_base_c=t_next, delta_k=np.zeros_like(t_next), t_un_c=t_next.copy())
    elif model in ("two-region-conserving", "two-region-literal"):
        form: TwoRegionForm = "literal" if model == "two-region-literal" else "conserving"
        new_state = two_region_step(state, supply_temp_c=u, room_flow_m3_s=flows, t_out_c=inputs.t_out_c,
                                    occupied=inputs.occupied, heater_duty=inputs.heater_duty, tau_s=tau_s, params=room_params,
                                    form=form)
    else:
        raise ValueError(f"unknown plant model {model!r}; known: {PLANT_MODEL_NAMES}")
    total_flow = float(np.add.reduce(flows))       # np.sum of the 1-D flows
    t_return = _mean(state.t_un_c)
    t_mx = float(mixed_air_temperature(t_return, inputs.t_out_c, inputs.recirc_fraction))
    power = ahu_power(total_flow_m3_s=total_flow, supply_temp_c=u, t_mixed_c=t_mx, heater_duty_sum=inputs.heater_duty,
                      params=ahu_params, q_he_kw=room_params.q_he_kw)
    return PlantTick(state=new_state, power=power, total_flow_m3_s=total_flow)


def clip_command(building: Building, supply_temp_c: float, recirc_fraction: float,
                 room_flow_m3_s: np.ndarray) -> tuple[float, float, np.ndarray, list[str]]:
    """Apply the equipment limits to a command: u and r to the AHU's range, each zone's flow to
    its maximum (scaled down), an equal-split zone's rooms to their mean. Returns the applied
    (u, r, flows) and one note per clip (empty if nothing was clipped)."""
    notes: list[str] = []
    lim = building.ahu
    u = supply_temp_c
    if not lim.supply_temp_min_c <= u <= lim.supply_temp_max_c:
        notes.append(f"supply_temp_c {u:.3f}->[{lim.supply_temp_min_c},{lim.supply_temp_max_c}]")
        u = float(np.clip(u, lim.supply_temp_min_c, lim.supply_temp_max_c))
    r = recirc_fraction
    if not lim.recirc_min <= r <= lim.recirc_max:
        notes.append(f"recirc_fraction {r:.3f}->[{lim.recirc_min},{lim.recirc_max}]")
        r = float(np.clip(r, lim.recirc_min, lim.recirc_max))
    flows = np.array(room_flow_m3_s, dtype=float)
    rooms = building.room_ids
    for z in building.zones:
        idx = [rooms.index(rid) for rid in z.room_ids]
        zone_total = flows[idx].sum()
        if zone_total > z.max_flow_m3_s + 1e-9:
            notes.append(f"zone {z.id} flow {zone_total:.3f}->{z.max_flow_m3_s}")
            flows[idx] *= z.max_flow_m3_s / zone_total
        if z.damper == "equal-split" and np.ptp(flows[idx]) > 1e-12:
            notes.append(f"zone {z.id} equal split")
            flows[idx] = flows[idx].mean()
    return u, r, flows, notes
