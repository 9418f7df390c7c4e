"""Room thermal models of ThermalSim (paper Eqs. 1 and 4-7), vectorised over rooms.

Every function takes physical inputs first, then the step ``tau_s`` [s] and the parameters,
and returns new arrays (no mutation). Temperatures [degC], flows [m^3/s], heat [kW],
capacities [kJ/K], so that (kW * s) / (kJ/K) = K.

Two-region forms (see docs/physics.md, "Deviation: energy-conserving two-region model"):

``"conserving"`` (default) - the ODE system

    C    dT_un/dt = rho sigma v (u - T_un) + alpha_ex (T_ex - T_un) + Q_ap O + alpha_in Delta
    C_oc dDelta/dt = Q_oc O + Q_he S_he - alpha_in Delta
    T_oc = T_un + Delta

integrated with forward Euler at ``tau_s``. The state is the unoccupied-region (room-air)
temperature and the heat alpha_in*Delta leaving the occupied region is deposited in the room,
as in the original ThermalSim code; the stored energy C T_un + C_oc Delta changes by exactly
the heat supplied (tested). It converges as tau -> 0, so it does not depend on the step.

``"literal"`` - Eqs. 4-7 exactly as printed in [1]: T_hv evolves by Eq. 4 (which omits the
coupling heat), Delta by Eq. 5, T_oc = T_hv + Delta (Eq. 6) and
T_un(t+1) = T_hv(t+1) + tau alpha_in / (C - C_oc) * Delta(t) (Eq. 7), whose offset scales with
the step (0.0024 Delta at 30 s, 0.0475 Delta at 600 s). Kept for comparison only.

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from thermalsim.physics.params import PhysicalParams

TwoRegionForm = Literal["conserving", "literal"]
TWO_REGION_FORMS: tuple[str, ...] = ("conserving", "literal")


@dataclass(frozen=True)
class RoomState:
    """Thermal state of every room (arrays of shape (n_rooms,)).

    t_base_c : the integrated room temperature [degC]: T_un for the "conserving" form and the
               single-region model, T_hv for the "literal" form.
    delta_k  : occupied-region offset Delta = T_oc - T_base [K] (0 for single region).
    t_un_c   : unoccupied-region temperature [degC] (equals t_base_c except in "literal").
    """

    t_base_c: np.ndarray
    delta_k: np.ndarray
    t_un_c: np.ndarray

    @property
    def t_oc_c(self) -> np.ndarray:
        """Occupied-region temperature T_oc = T_base + Delta [degC] (Eq. 6)."""
        return self.t_base_c + self.delta_k

    @classmethod
    def uniform(cls, n_rooms: int, t_c: float, delta_k: float = 0.0) -> "RoomState":
        t = np.full(n_rooms, float(t_c))
        return cls(t_base_c=t.copy(), delta_k=np.full(n_rooms, float(delta_k)), t_un_c=t.copy())


def _arr(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)


def room_air_heat_kw(
    t_room_c: ArrayLike, supply_temp_c: ArrayLike, room_flow_m3_s: ArrayLike, t_out_c: ArrayLike,
    params: PhysicalParams,
) -> np.ndarray:
    """HVAC plus envelope heat into a room [kW]: rho sigma v (u - T) + alpha_ex (T_ex - T)."""
    t = _arr(t_room_c)
    return params.rho_sigma_kj_m3_k * _arr(room_flow_m3_s) * (_arr(supply_temp_c) - t) + params.alpha_ex_kw_k * (
        _arr(t_out_c) - t
    )


def single_region_step(
    t_room_c: ArrayLike, *, supply_temp_c: ArrayLike, room_flow_m3_s: ArrayLike, t_out_c: ArrayLike,
    occupied: ArrayLike, tau_s: float, params: PhysicalParams,
) -> np.ndarray:
    """One forward-Euler step of the single-region model, Eq. 1 in [1].

    C (T+ - T)/tau = rho sigma v (u - T) + alpha_ex (T_ex - T) + (Q_oc + Q_ap) O

    ``room_flow_m3_s`` is the supply-air flow INTO the room (the paper's v/n_r with equal split).
    Returns T(t + tau) [degC].
    """
    t = _arr(t_room_c)
    heat = room_air_heat_kw(t, supply_temp_c, room_flow_m3_s, t_out_c, params)
    heat = heat + (params.q_oc_kw + params.q_ap_kw) * _arr(occupied)
    return t + tau_s * heat / params.c_room_kj_k


def steady_state_single_region(
    *, supply_temp_c: float, room_flow_m3_s: float, t_out_c: float, occupied: float, params: PhysicalParams
) -> float:
    """Fixed point of Eq. 1 for constant inputs [degC] (hand-derivable; used in tests)."""
    g_hvac = params.rho_sigma_kj_m3_k * room_flow_m3_s
    q = (params.q_oc_kw + params.q_ap_kw) * occupied
    return (g_hvac * supply_temp_c + params.alpha_ex_kw_k * t_out_c + q) / (g_hvac + params.alpha_ex_kw_k)


def two_region_derivatives(
    t_un_c: ArrayLike, delta_k: ArrayLike, *, supply_temp_c: ArrayLike, room_flow_m3_s: ArrayLike,
    t_out_c: ArrayLike, occupied: ArrayLike, heater_duty: ArrayLike, params: PhysicalParams,
) -> tuple[np.ndarray, np.ndarray]:
    """Right-hand side of the energy-conserving two-region ODEs [K/s] (see module docstring)."""
    o = _arr(occupied)
    d = _arr(delta_k)
    coupling_kw = params.alpha_in_kw_k * d
    room_kw = room_air_heat_kw(t_un_c, supply_temp_c, room_flow_m3_s, t_out_c, params) + params.q_ap_kw * o + coupling_kw
    occ_kw = params.q_oc_kw * o + params.q_he_kw * _arr(heater_duty) - coupling_kw
    return room_kw / params.c_room_kj_k, occ_kw / params.c_oc_kj_k


def two_region_step(
    state: RoomState, *, supply_temp_c: ArrayLike, room_flow_m3_s: ArrayLike, t_out_c: ArrayLike,
    occupied: ArrayLike, heater_duty: ArrayLike, tau_s: float, params: PhysicalParams,
    form: TwoRegionForm = "conserving",
) -> RoomState:
    """One forward-Euler step of the two-region model, Eqs. 4-7 in [1].

    ``form="conserving"`` integrates the energy-conserving ODEs (default, documented deviation);
    ``form="literal"`` applies Eqs. 4-7 as printed. Inputs are held constant over the step.
    """
    if form == "conserving":
        dt, dd = two_region_derivatives(
            state.t_base_c, state.delta_k, supply_temp_c=supply_temp_c, room_flow_m3_s=room_flow_m3_s,
            t_out_c=t_out_c, occupied=occupied, heater_duty=heater_duty, params=params,
        )
        t_next = state.t_base_c + tau_s * dt
        return RoomState(t_base_c=t_next, delta_k=state.delta_k + tau_s * dd, t_un_c=t_next.copy())
    if form == "literal":
        o = _arr(occupied)
        t_hv = state.t_base_c
        heat = room_air_heat_kw(t_hv, supply_temp_c, room_flow_m3_s, t_out_c, params) + params.q_ap_kw * o  # Eq. 4
        t_hv_next = t_hv + tau_s * heat / params.c_room_kj_k
        d = state.delta_k
        d_next = d + tau_s * (params.q_oc_kw * o + params.q_he_kw * _arr(heater_duty) - params.alpha_in_kw_k * d) / (
            params.c_oc_kj_k
        )  # Eq. 5
        t_un_next = t_hv_next + tau_s * params.alpha_in_kw_k / (params.c_room_kj_k - params.c_oc_kj_k) * d  # Eq. 7
        return RoomState(t_base_c=t_hv_next, delta_k=d_next, t_un_c=t_un_next)
    raise ValueError(f"unknown two-region form {form!r}; known: {TWO_REGION_FORMS}")


def steady_delta_k(*, occupied: ArrayLike, heater_duty: ArrayLike, params: PhysicalParams) -> np.ndarray:
    """Steady occupied-region offset Delta = (Q_oc O + Q_he S_he) / alpha_in [K] (Eq. 5 at rest)."""
    return (params.q_oc_kw * _arr(occupied) + params.q_he_kw * _arr(heater_duty)) / params.alpha_in_kw_k


def euler_stability_limit_s(params: PhysicalParams, max_room_flow_m3_s: float) -> float:
    """Largest forward-Euler step [s] that keeps both modes stable and non-oscillating.

    The room mode decays at (rho sigma v + alpha_ex)/C and the occupied-region mode at
    alpha_in/C_oc [1/s]; Euler is monotone (no overshoot) for tau <= 1/rate.
    """
    room_rate = (params.rho_sigma_kj_m3_k * max_room_flow_m3_s + params.alpha_ex_kw_k) / params.c_room_kj_k
    occ_rate = params.alpha_in_kw_k / params.c_oc_kj_k
    return float(1.0 / max(room_rate, occ_rate))
