"""AHU power and energy (paper Eqs. 2, 8 and 10).

P = rho sigma V (u - T_cu)/eta_h + rho sigma V (T_mx - T_cu)/eta_c + k_f V^2 + Q_he sum S_he

with V the total supply flow [m^3/s], u the supply temperature [degC], T_mx the mixed-air
temperature r T_return + (1 - r) T_ex, and T_cu = min(u, T_mx) the cooling-coil leaving
temperature (the cheapest admissible choice: the air is either only heated from T_mx to u or
only cooled from T_mx to u). The paper prints V eta (u - T_cu); ThermalSim uses the
physically consistent form with rho sigma and division by the efficiency (docs/physics.md). The SPOT fan's power is
negligible and not counted ([1] §3.4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from thermalsim.physics.params import PhysicalParams


def mixed_air_temperature(t_return_c: ArrayLike, t_out_c: ArrayLike, recirc_fraction: ArrayLike) -> np.ndarray:
    """Mixed-air temperature T_mx = r T_return + (1 - r) T_ex [degC] (a float for floats)."""
    if type(t_return_c) is float and type(t_out_c) is float and type(recirc_fraction) is float:
        # the same two products and sum as the array form, without three array conversions
        return recirc_fraction * t_return_c + (1.0 - recirc_fraction) * t_out_c   # type: ignore[return-value]
    r = np.asarray(recirc_fraction, dtype=float)
    return r * np.asarray(t_return_c, dtype=float) + (1.0 - r) * np.asarray(t_out_c, dtype=float)


@dataclass(frozen=True)
class AhuPower:
    """Power breakdown of one step [kW] and the coil temperatures [degC]."""

    heating_kw: float
    cooling_kw: float
    fan_kw: float
    spot_heater_kw: float
    t_mixed_c: float
    t_coil_c: float

    @property
    def total_kw(self) -> float:
        return self.heating_kw + self.cooling_kw + self.fan_kw + self.spot_heater_kw


def ahu_power(
    *, total_flow_m3_s: float, supply_temp_c: float, t_mixed_c: float, heater_duty_sum: ArrayLike,
    params: PhysicalParams, q_he_kw: ArrayLike | None = None,
) -> AhuPower:
    """AHU (+ SPOT heater) power of one step, Eq. 8 in [1] (Eq. 2 when no heater runs).

    ``heater_duty_sum`` is the sum of the SPOT heater duties S_he [-], or the duty of each room
    (an array); the heater term is Q_he * sum(S_he) with Q_he = ``q_he_kw`` [kW] (one value or
    one per room, for buildings whose rooms override it) or ``params.q_he_kw``.
    """
    q_he = params.q_he_kw if q_he_kw is None else q_he_kw
    spot_kw = float(np.sum(np.asarray(q_he, dtype=float) * np.asarray(heater_duty_sum, dtype=float)))
    return ahu_power_kw(total_flow_m3_s=float(total_flow_m3_s), supply_temp_c=float(supply_temp_c),
                        t_mixed_c=float(t_mixed_c), spot_heater_kw=spot_kw, params=params)


def ahu_power_kw(*, total_flow_m3_s: float, supply_temp_c: float, t_mixed_c: float, spot_heater_kw: float,
                 params: PhysicalParams) -> AhuPower:
    """Eq. 8 in [1] on plain floats, the SPOT heaters' power Q_he sum S_he [kW] already summed
    (``ahu_power`` sums it; the plant kernel sums it room by room): flow V [m^3/s], supply
    temperature u and mixed-air temperature T_mx [degC]."""
    return ahu_power_terms(total_flow_m3_s, supply_temp_c, t_mixed_c, spot_heater_kw, params.rho_sigma_kj_m3_k,
                           params.eta_heating, params.eta_cooling, params.k_fan_kw_s2_m6)


def ahu_power_terms(total_flow_m3_s: float, supply_temp_c: float, t_mixed_c: float, spot_heater_kw: float,
                    rho_sigma_kj_m3_k: float, eta_heating: float, eta_cooling: float,
                    k_fan_kw_s2_m6: float) -> AhuPower:
    """``ahu_power_kw`` with the AHU constants given (rho sigma [kJ/(m^3 K)], the coil
    efficiencies [-], the fan coefficient [kW s^2/m^6]): what a caller stepping many ticks
    unpacks once (the plant kernel). Eq. 8 in [1] with T_cu = min(u, T_mx)."""
    v = total_flow_m3_s
    t_cu = min(supply_temp_c, t_mixed_c)
    g = rho_sigma_kj_m3_k * v
    return _new_ahu_power(g * (supply_temp_c - t_cu) / eta_heating, g * (t_mixed_c - t_cu) / eta_cooling,
                          k_fan_kw_s2_m6 * v * v, spot_heater_kw, t_mixed_c, t_cu)


def _new_ahu_power(heating_kw: float, cooling_kw: float, fan_kw: float, spot_heater_kw: float, t_mixed_c: float,
                   t_coil_c: float) -> AhuPower:
    """``AhuPower(...)`` with the fields in order: an equal instance with the same ``__dict__``
    (same order), without the frozen dataclass's ``object.__setattr__`` per field (a tick's
    power is built once per tick; tests/test_plant_kernel.py holds the two equal)."""
    power = _NEW(AhuPower)
    d = power.__dict__
    d["heating_kw"] = heating_kw
    d["cooling_kw"] = cooling_kw
    d["fan_kw"] = fan_kw
    d["spot_heater_kw"] = spot_heater_kw
    d["t_mixed_c"] = t_mixed_c
    d["t_coil_c"] = t_coil_c
    return power


_NEW = object.__new__


def energy_kwh(power_kw: ArrayLike, tau_s: float) -> float:
    """Energy E = sum_t P(t) tau / 3600 [kWh], Eq. 10 in [1]; power_kw holds one value per step."""
    return float(np.sum(np.asarray(power_kw, dtype=float)) * tau_s / 3600.0)
