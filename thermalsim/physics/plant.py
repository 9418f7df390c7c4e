"""The plant kernel: one pure function for one 30-s tick of the whole building.

``plant_tick(state, inputs, ...)`` integrates every room over [t_k, t_k + tau) with the
scenario's thermal model (Eq. 1, or Eqs. 4-7 in the conserving or literal form, see
``thermalsim.physics.thermal``) and returns the next state with the AHU's power over the tick
(Eq. 8 with the SPOT heaters). ``PlantKernel`` is that function with the parameters unpacked
once (``plant_tick`` builds one per call); the plant service (services/plant, in both run
modes) and the tests all step it, so there is one plant simulator in ThermalSim.

``clip_command`` applies the equipment limits to a controller command (BOPTEST's convention:
the clip is reported, never silent). ``measure`` is what the building's sensors report of a
state: the room-air temperature, the occupied-zone (desk) temperature, the return-air
temperature; the model's internal state (T_base, Delta) is not a measurement.

Units: temperatures [degC], flows [m^3/s], power [kW], tau [s].

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from numpy.typing import ArrayLike

from thermalsim.building import Building
from thermalsim.physics.params import PhysicalParams
from thermalsim.physics.power import AhuPower, ahu_power_terms, mixed_air_temperature
from thermalsim.physics.thermal import RoomState, two_region_step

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
    """What acts on the building over one tick [t_k, t_k + tau), in room order: arrays, or lists
    of Python numbers (the plant service passes its messages' values as lists)."""

    supply_temp_c: float            # applied supply-air temperature u [degC]
    recirc_fraction: float          # applied recirculated fraction r [-]
    room_flow_m3_s: ArrayLike       # applied flow into each room v [m^3/s]
    t_out_c: float                  # outdoor temperature T_ex [degC]
    occupied: ArrayLike             # actual occupancy O [0/1]
    heater_duty: ArrayLike          # SPOT heater duty S_he [0..1]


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
    """``np.mean`` of a 1-D float array - the same sum (``np.add.reduce``, see ``_sum``) and
    division by the count, bit for bit - without numpy's per-call dispatch."""
    return _sum(x.tolist()) / x.size


def return_air_temperature_c(t_un_c: list[float]) -> float:
    """The return-air temperature of ``measure`` from the room-air temperatures as Python
    floats [degC]: their mean, ``np.mean`` bit for bit (``_mean``)."""
    return _sum(t_un_c) / len(t_un_c)


def measure(state: RoomState) -> Measurements:
    """The sensor readings of a state. Return air is the mean room-air temperature (paper §2:
    T_return = mean unoccupied-region temperature, as in Eq. 8's mixing)."""
    return Measurements(t_room_c=state.t_un_c, t_desk_c=state.t_oc_c, t_return_c=_mean(state.t_un_c))


def _sum(values: list[float]) -> float:
    """``np.add.reduce`` of a 1-D float array, bit for bit, on a list: numpy adds fewer than 8
    values one after the other from 0.0 (from 8 on it sums pairwise, so those go to numpy)."""
    if len(values) >= 8:
        return float(np.add.reduce(np.array(values, dtype=float)))
    acc = 0.0
    for x in values:
        acc += x
    return acc


def _floats(x: ArrayLike, n: int, name: str) -> list[float]:
    """One value per room as Python numbers (an array's ``tolist``; a scalar repeated; a list
    as it is: its elements must be Python floats or ints - int arithmetic with a float is the
    float arithmetic of the converted int)."""
    if type(x) is list:
        if len(x) != n:
            raise ValueError(f"{name} has {len(x)} values; the plant has {n} rooms")
        return x
    values = np.asarray(x, dtype=float)
    if values.ndim == 0:
        return [float(values)] * n
    if values.shape != (n,):
        raise ValueError(f"{name} has shape {values.shape}; the plant has {n} rooms")
    return values.tolist()


@dataclass(frozen=True)
class PlantKernel:
    """``plant_tick`` with its parameters unpacked once, for a building of ``n_rooms`` rooms.

    ``step(state, inputs)`` is the pure tick function: the default energy-conserving
    two-region model (and the single-region Eq. 1) is computed room by room on Python floats -
    the same IEEE operations, in the same order, as the array forms in
    ``thermalsim.physics.thermal`` (tests/test_plant_kernel.py holds them equal bit for bit),
    without some 40 numpy calls on 5-element arrays per tick. The literal form (comparison
    only) calls ``two_region_step``.
    """

    model: str
    tau_s: float
    room_params: PhysicalParams
    ahu_params: PhysicalParams
    n_rooms: int

    def __post_init__(self) -> None:
        if self.model not in PLANT_MODEL_NAMES:
            raise ValueError(f"unknown plant model {self.model!r}; known: {PLANT_MODEL_NAMES}")
        p, n = self.room_params, self.n_rooms
        per_room = {name: _floats(getattr(p, name), n, f"room parameter {name}") for name in (
            "rho_kg_m3", "sigma_kj_kg_k", "c_room_kj_k", "c_oc_kj_k", "alpha_ex_kw_k", "alpha_in_kw_k", "q_ap_kw",
            "q_oc_kw", "q_he_kw")}
        # rho sigma per room: the product ``PhysicalParams.rho_sigma_kj_m3_k`` forms
        rho_sigma = [rho * sigma for rho, sigma in zip(per_room["rho_kg_m3"], per_room["sigma_kj_kg_k"])]
        # per room: (rho sigma, alpha_ex, Q_ap, alpha_in, Q_oc, Q_he, C, C_oc, Q_oc + Q_ap) [kJ/(m^3 K), kW/K, kW, kJ/K]
        coefficients = tuple(zip(rho_sigma, per_room["alpha_ex_kw_k"], per_room["q_ap_kw"], per_room["alpha_in_kw_k"],
                                 per_room["q_oc_kw"], per_room["q_he_kw"], per_room["c_room_kj_k"],
                                 per_room["c_oc_kj_k"],
                                 [q_oc + q_ap for q_oc, q_ap in zip(per_room["q_oc_kw"], per_room["q_ap_kw"])]))
        object.__setattr__(self, "_rooms", coefficients)
        object.__setattr__(self, "_q_he_kw", tuple(per_room["q_he_kw"]))
        a = self.ahu_params        # Eq. 8's constants: rho sigma [kJ/(m^3 K)], eta_h, eta_c [-], k_f [kW s^2/m^6]
        object.__setattr__(self, "_ahu", (a.rho_sigma_kj_m3_k, a.eta_heating, a.eta_cooling, a.k_fan_kw_s2_m6))

    def step(self, state: RoomState, inputs: PlantInputs) -> PlantTick:
        """One tick: next state (Eq. 1 or Eqs. 4-7) and AHU power (Eq. 8) [1]; see ``plant_tick``."""
        n = self.n_rooms
        t_base, delta, t_un, power, total_flow = self.step_values(
            _floats(state.t_base_c, n, "t_base_c"), _floats(state.delta_k, n, "delta_k"),
            _floats(state.t_un_c, n, "t_un_c"), supply_temp_c=inputs.supply_temp_c,
            recirc_fraction=inputs.recirc_fraction, room_flow_m3_s=_floats(inputs.room_flow_m3_s, n, "room_flow_m3_s"),
            t_out_c=inputs.t_out_c, occupied=_floats(inputs.occupied, n, "occupied"),
            heater_duty=_floats(inputs.heater_duty, n, "heater_duty"))
        new_state = RoomState(t_base_c=np.array(t_base), delta_k=np.array(delta), t_un_c=np.array(t_un))
        return PlantTick(state=new_state, power=power, total_flow_m3_s=total_flow)

    def step_values(self, t_base_c: list[float], delta_k: list[float], t_un_c: list[float], *, supply_temp_c: float,
                    recirc_fraction: float, room_flow_m3_s: list[float], t_out_c: float,
                    occupied: Sequence[float], heater_duty: list[float]
                    ) -> tuple[list[float], list[float], list[float], AhuPower, float]:
        """``step`` on Python floats in room order (what the plant service keeps between ticks):
        the state at t_k (T_base [degC], Delta [K], T_un [degC]) and the tick's inputs (u [degC],
        r [-], v [m^3/s], T_ex [degC], O [0/1], S_he [0..1]) give the state at t_{k+1}, the AHU
        power (Eq. 8) and V [m^3/s]. ``step`` is this function between arrays, so both are the
        same arithmetic. The lists are read, never changed; the state lists returned are new."""
        n, tau = self.n_rooms, self.tau_s
        u, t_out = float(supply_temp_c), float(t_out_c)
        flows, duty = room_flow_m3_s, heater_duty
        rooms: tuple[tuple[float, ...], ...] = self._rooms          # type: ignore[attr-defined]
        t_next: list[float]
        d_next: list[float]
        if self.model == "two-region-conserving":
            t_next, d_next = [], []
            for (rs, a_ex, q_ap, a_in, q_oc, q_he, c, c_oc, _), t, d, v, o, h in zip(
                    rooms, t_base_c, delta_k, flows, occupied, duty):
                coupling_kw = a_in * d
                room_kw = rs * v * (u - t) + a_ex * (t_out - t) + q_ap * o + coupling_kw
                occ_kw = q_oc * o + q_he * h - coupling_kw
                t_next.append(t + tau * (room_kw / c))
                d_next.append(d + tau * (occ_kw / c_oc))
            t_un_next = t_next
        elif self.model == "single-region":
            t_next = [t + tau * (rs * v * (u - t) + a_ex * (t_out - t) + q_sum * o) / c
                      for (rs, a_ex, _, _, _, _, c, _, q_sum), t, v, o in zip(rooms, t_base_c, flows, occupied)]
            d_next, t_un_next = [0.0] * n, t_next
        else:
            literal = two_region_step(RoomState(t_base_c=np.array(t_base_c), delta_k=np.array(delta_k),
                                                t_un_c=np.array(t_un_c)),
                                      supply_temp_c=u, room_flow_m3_s=np.array(flows), t_out_c=t_out,
                                      occupied=np.array(occupied), heater_duty=np.array(duty), tau_s=tau,
                                      params=self.room_params, form="literal")
            t_next, d_next, t_un_next = literal.t_base_c.tolist(), literal.delta_k.tolist(), literal.t_un_c.tolist()
        total_flow = _sum(flows)
        t_return = _sum(t_un_c) / n
        t_mx = mixed_air_temperature(t_return, t_out, float(recirc_fraction))
        q_he_kw: tuple[float, ...] = self._q_he_kw                   # type: ignore[attr-defined]
        power = ahu_power_terms(total_flow, u, float(t_mx), _sum([q * h for q, h in zip(q_he_kw, duty)]),
                                *self._ahu)                   # type: ignore[attr-defined]
        return t_next, d_next, t_un_next, power, total_flow


def plant_tick(state: RoomState, inputs: PlantInputs, *, model: str, tau_s: float, room_params: PhysicalParams,
               ahu_params: PhysicalParams) -> PlantTick:
    """One tick of the plant: next state (Eq. 1 or Eqs. 4-7) and AHU power (Eq. 8) [1].

    ``room_params`` holds one value per room in each field (``Building.stacked_params``) or one
    value for every room; ``ahu_params`` the AHU-level constants. The power uses the state at
    t_k: the return air (the mean room-air temperature) mixed with outdoor air,
    T_mx = r T_return + (1 - r) T_ex, and T_cu = min(u, T_mx). The single-region model (Eq. 1)
    has no occupied region: a running SPOT heater warms nothing there (Delta stays 0) but its
    power is still counted. A caller stepping many ticks builds a ``PlantKernel`` once.
    """
    return PlantKernel(model=model, tau_s=tau_s, room_params=room_params, ahu_params=ahu_params,
                       n_rooms=len(state.t_base_c)).step(state, inputs)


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
