"""The controller plug-in interface.

A central controller is a pure object: it is built once per run from a ``ControllerContext``
and asked for a ``Decision`` at every decision tick (every 10 min by default) with an
``Observation``. The controller service (services/controller) turns observations from the bus
into ``Observation`` objects and decisions into ``AhuCommand`` messages; controllers never
touch the bus. Two-timescale rule (paper §3.3): the supply temperature u may change only on
the hour; flows every decision. The controller service enforces it, once, for every
controller (``hold_supply_temp``).

Measurements vs model state: ``t_oc_c`` and ``t_un_c`` are what the building's sensors read;
``t_base_c`` and ``delta_k`` are the two-region model's state as the controller service
*estimates* it from measurements only (thermalsim.control.estimator), never the plant's own.
A controller declares what it reads (``consumes`` in thermalsim.control.registry); fields it
does not consume are NaN (room arrays) or empty (forecasts).
"""
from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from thermalsim.building import Building
from thermalsim.physics.comfort import ComfortBand


@dataclass(frozen=True)
class ControllerContext:
    """What a controller knows for the whole run."""

    building: Building
    season: str                          # "summer" | "winter"
    comfort: tuple[ComfortBand, ...]     # one per room, building order
    start: dt.datetime                   # local time at tick 0
    spot_enabled: bool                   # SPOT agents run in the building
    tick_s: int = 30
    decision_period_ticks: int = 20      # flows every 10 min (paper §3.3)
    supply_temp_period_ticks: int = 120  # u only on the hour (paper §3.3)
    horizon_steps: int = 144             # MPC horizon in decision periods (24 h)
    plant_model: str = "two-region-conserving"
    options: dict = field(default_factory=dict)   # controller-specific options from the scenario

    def local_time(self, sim_time_s: int) -> dt.datetime:
        return self.start + dt.timedelta(seconds=int(sim_time_s))


@dataclass(frozen=True)
class Observation:
    """Inputs of one decision (arrays in building room order)."""

    tick: int
    sim_time_s: int
    local_time: dt.datetime
    t_oc_c: np.ndarray                   # (n_rooms,) measured occupied-zone (desk) temperature at t_k [degC]
    t_un_c: np.ndarray                   # (n_rooms,) measured room-air (unoccupied-region) temperature at t_k [degC]
    t_base_c: np.ndarray                 # (n_rooms,) ESTIMATED model state T_base at t_k [degC] (estimator)
    delta_k: np.ndarray                  # (n_rooms,) ESTIMATED occupied-region offset Delta at t_k [K]
    occupied_now: np.ndarray             # (n_rooms,) measured (actual) occupancy over tick k
    occupied_recent: np.ndarray          # (n_rooms,) 1 if measured occupied at any tick of the last period
    t_out_now_c: float                   # outdoor temperature over tick k
    weather_forecast_c: np.ndarray       # (H,) forecast means per decision period from t_k
    occupancy_forecast: np.ndarray       # (n_rooms, H) predicted occupancy per decision period from t_k
    spot_fan_m_s: np.ndarray             # (n_rooms,) SPOT fan speed in the previous tick
    spot_heater_duty: np.ndarray         # (n_rooms,) SPOT heater duty in the previous tick
    previous: "Decision | None" = None   # the last decision applied


@dataclass(frozen=True)
class Decision:
    """A controller's command for the next decision period."""

    supply_temp_c: float
    recirc_fraction: float
    room_flow_m3_s: np.ndarray           # (n_rooms,) flow into each room [m^3/s]
    status: str = "ok"                   # ok | fallback-shifted | fallback-schedule
    comfort_slack_k: float = 0.0
    planned_heater_duty: np.ndarray = field(default_factory=lambda: np.zeros(0))
    planned_fan_effect_pmv: np.ndarray = field(default_factory=lambda: np.zeros(0))
    note: str = ""


@runtime_checkable
class Controller(Protocol):
    """Plug-in interface every central controller implements."""

    name: str

    def decide(self, obs: Observation) -> Decision:  # pragma: no cover - protocol
        ...


def hold_supply_temp(supply_temp_c: float, previous_c: float | None, local_time: dt.datetime) -> tuple[float, bool]:
    """The two-timescale rule of paper §3.3: u may change only on the hour.

    Returns (the u to apply [degC], whether the controller's u was overridden). The first
    decision of a run (no ``previous_c``) may set any u.
    """
    on_the_hour = local_time.minute == 0 and local_time.second == 0
    if previous_c is not None and not on_the_hour and abs(supply_temp_c - previous_c) > 1e-9:
        return previous_c, True
    return supply_temp_c, False


def zone_flows_to_rooms(building: Building, zone_flow_m3_s: np.ndarray) -> np.ndarray:
    return building.room_flows_from_zone_flows(zone_flow_m3_s)
