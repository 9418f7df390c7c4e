"""Plant physics of ThermalSim: thermal models (paper Eqs. 1, 4-7), AHU power (Eqs. 2, 8),
linear PMV comfort (Eq. 11). Pure numpy functions; no I/O, no global state."""
from thermalsim.physics.params import PhysicalParams, PAPER_PARAMS, PARAMETER_SOURCES
from thermalsim.physics.comfort import (
    ComfortBand, SEASON_BANDS_C, linear_pmv, pmv_bounds, fan_cooling_effect, FAN_MAX_USEFUL_M_S,
)
from thermalsim.physics.thermal import (
    RoomState, single_region_step, two_region_step, two_region_derivatives, steady_state_single_region,
)
from thermalsim.physics.power import AhuPower, ahu_power, mixed_air_temperature, energy_kwh

__all__ = [
    "PhysicalParams", "PAPER_PARAMS", "PARAMETER_SOURCES",
    "ComfortBand", "SEASON_BANDS_C", "linear_pmv", "pmv_bounds", "fan_cooling_effect", "FAN_MAX_USEFUL_M_S",
    "RoomState", "single_region_step", "two_region_step", "two_region_derivatives",
    "steady_state_single_region",
    "AhuPower", "ahu_power", "mixed_air_temperature", "energy_kwh",
]
