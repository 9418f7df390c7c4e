"""State estimation for model-based controllers: the model's state from measurements only.

A building measures one air temperature per room (``RoomStates.t_un_c``), the occupancy
(``OccupancyActual``) and what its SPOT devices were told to do (``SpotCommand``); it cannot
measure the two-region model's occupied-region offset Delta. The MPC's model state
(T_base, Delta) is therefore estimated, in simulation exactly as against a real building.

Why an open-loop observer is exact here (docs/physics.md, "State estimation"): in the
two-region model the offset obeys (Eq. 5 of [1], as the plant integrates it at tau = 30 s)

    Delta(k+1) = Delta(k) + tau / C_oc * (Q_oc O(k) + Q_he S_he(k) - alpha_in Delta(k)),

which does not depend on any temperature: it is driven only by the measured occupancy O and
the SPOT heater duty S_he. Iterating the same recursion from the same initial value gives the
plant's Delta exactly; from a wrong initial value the error decays as (1 - tau alpha_in/C_oc)^k,
a time constant C_oc/alpha_in = 1404 s (23 min) with the paper's parameters. The room state
is then read off the measured room air: T_base = T_un for the energy-conserving form and the
single-region model; for the literal form (Eq. 7 of [1]) T_hv(k) = T_un(k) - tau alpha_in /
(C - C_oc) * Delta(k - 1).

The estimator does not know that a simulated day may reset the plant at midnight
(``plant.reset_daily``): at midnight rooms have been empty for hours and Delta has decayed to
~1e-7 K, which is what the estimate then carries.

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from thermalsim.physics.params import PhysicalParams


@dataclass
class DeltaObserver:
    """Open-loop observer of the occupied-region offset and the model state (module docstring).

    ``params`` holds one value per room in each field (``Building.stacked_params``); ``model``
    is the plant model the controller assumes; ``tau_s`` the plant tick [s].
    """

    params: PhysicalParams
    model: str
    tau_s: float
    n_rooms: int
    initial_delta_k: float = 0.0
    delta_k: np.ndarray = field(init=False)          # estimate of Delta at the current tick [K]
    previous_delta_k: np.ndarray = field(init=False)  # estimate at the tick before [K]

    def __post_init__(self) -> None:
        self.delta_k = np.full(self.n_rooms, float(self.initial_delta_k))
        self.previous_delta_k = self.delta_k.copy()

    def advance(self, occupied: np.ndarray, heater_duty: np.ndarray) -> None:
        """Move the estimate one tick on with that tick's measured occupancy and heater duty."""
        if self.model == "single-region":
            return                                      # no occupied region: Delta = 0
        p = self.params
        d = self.delta_k
        # the plant's own expression (thermalsim.physics.thermal.two_region_derivatives), so
        # that the estimate reproduces the plant's Delta to the last bit from the same start
        occ_kw = p.q_oc_kw * np.asarray(occupied, dtype=float) + p.q_he_kw * np.asarray(heater_duty, dtype=float) \
            - p.alpha_in_kw_k * d
        self.previous_delta_k = d
        self.delta_k = d + self.tau_s * (occ_kw / p.c_oc_kj_k)

    def state(self, t_room_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_base [degC], Delta [K]) at the current tick from the measured room air T_un."""
        t_un = np.asarray(t_room_c, dtype=float)
        if self.model == "single-region":
            return t_un.copy(), np.zeros(self.n_rooms)
        if self.model == "two-region-literal":
            p = self.params
            return t_un - self.tau_s * p.alpha_in_kw_k / (p.c_room_kj_k - p.c_oc_kj_k) * self.previous_delta_k, \
                self.delta_k.copy()
        return t_un.copy(), self.delta_k.copy()
