"""Linear PMV comfort model used by ThermalSim and SPOT (paper Eq. 11).

PMV = P1 * T_oc - P2 * v_a + P3 * v_a^2 - P4, with T_oc the occupied-region temperature [degC]
and v_a the air speed at the occupant produced by the SPOT fan [m/s]. Coefficients from the
original ThermalSim configuration (docs/physics.md). The occupant's requirement is a temperature
band in still air, turned into PMV bounds with the same formula at v_a = 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

P1 = 0.2466
P2 = 1.4075
P3 = 0.581
P4 = 5.4668

#: The fan's cooling effect P2 v - P3 v^2 increases on [0, P2/(2 P3)] [m/s] (about 1.211 m/s).
FAN_MAX_USEFUL_M_S = P2 / (2.0 * P3)
#: Largest fan cooling effect in PMV units, P2^2 / (4 P3) (about 0.852).
FAN_MAX_EFFECT_PMV = P2 * P2 / (4.0 * P3)

#: Still-air temperature bands of the paper's evaluation (§4.3) [degC].
SEASON_BANDS_C: dict[str, tuple[float, float]] = {"summer": (23.0, 25.0), "winter": (21.0, 23.0)}


def linear_pmv(t_oc_c: ArrayLike, v_air_m_s: ArrayLike = 0.0) -> np.ndarray:
    """Linear PMV, Eq. 11 in [1].

    Parameters
    ----------
    t_oc_c : occupied-region air temperature [degC]
    v_air_m_s : air speed at the occupant from the SPOT fan [m/s]

    Returns
    -------
    PMV [-] (ASHRAE 7-point scale units)
    """
    t = np.asarray(t_oc_c, dtype=float)
    v = np.asarray(v_air_m_s, dtype=float)
    return P1 * t - P2 * v + P3 * v * v - P4


def fan_cooling_effect(v_air_m_s: ArrayLike) -> np.ndarray:
    """PMV reduction P2 v - P3 v^2 produced by the fan [-]; monotone for v <= FAN_MAX_USEFUL_M_S."""
    v = np.asarray(v_air_m_s, dtype=float)
    return P2 * v - P3 * v * v


def fan_speed_for_effect(effect_pmv: ArrayLike) -> np.ndarray:
    """Smallest fan speed [m/s] whose cooling effect equals ``effect_pmv`` (clipped to [0, max])."""
    w = np.clip(np.asarray(effect_pmv, dtype=float), 0.0, FAN_MAX_EFFECT_PMV)
    # root of P3 v^2 - P2 v + w = 0 on the increasing branch
    disc = np.maximum(P2 * P2 - 4.0 * P3 * w, 0.0)
    return (P2 - np.sqrt(disc)) / (2.0 * P3)


@dataclass(frozen=True)
class ComfortBand:
    """An occupant's comfort requirement: still-air temperature band [degC] and its PMV bounds."""

    t_low_c: float
    t_high_c: float

    def __post_init__(self) -> None:
        if not (self.t_low_c < self.t_high_c):
            raise ValueError(f"comfort band needs t_low_c < t_high_c, got [{self.t_low_c}, {self.t_high_c}]")

    @property
    def pmv_low(self) -> float:
        return float(linear_pmv(self.t_low_c, 0.0))

    @property
    def pmv_high(self) -> float:
        return float(linear_pmv(self.t_high_c, 0.0))

    @classmethod
    def for_season(cls, season: str) -> "ComfortBand":
        if season not in SEASON_BANDS_C:
            raise ValueError(f"unknown season {season!r}; known: {sorted(SEASON_BANDS_C)}")
        return cls(*SEASON_BANDS_C[season])


def pmv_bounds(band: ComfortBand) -> tuple[float, float]:
    """(PMV_low, PMV_high) of a still-air temperature band (Eq. 11 at v_a = 0)."""
    return band.pmv_low, band.pmv_high
