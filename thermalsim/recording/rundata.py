"""The arrays of one recorded run, as the analyser sees them (built from an MCAP file by
``thermalsim.recording.reader.load_run``). Shapes: (n_ticks,) or (n_ticks, n_rooms); tick k
covers [k*tick_s, (k+1)*tick_s) seconds after the run start."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class RunData:
    run_id: str
    metadata: dict[str, Any]          # scenario (parsed TOML), seed, versions, start date, season...
    tick_s: int
    room_ids: tuple[str, ...]
    start_date: str                   # ISO date of the first simulated day (local midnight = tick 0)
    season: str                       # "summer" | "winter"
    pmv_low: np.ndarray               # (n_rooms,) comfort bounds (Eq. 11 at v_a = 0)
    pmv_high: np.ndarray
    t_low_c: np.ndarray               # (n_rooms,) still-air comfort band [degC]
    t_high_c: np.ndarray
    sim_time_s: np.ndarray            # (n_ticks,) int, start of each tick
    t_oc_c: np.ndarray                # (n_ticks, n_rooms) occupied-region temperature at the start of the tick
    t_un_c: np.ndarray                # (n_ticks, n_rooms) unoccupied-region temperature at the start of the tick
    occupied: np.ndarray              # (n_ticks, n_rooms) uint8 ACTUAL occupancy over the tick
    fan_speed_m_s: np.ndarray         # (n_ticks, n_rooms) SPOT fan air speed over the tick (0 if no SPOT)
    heater_duty: np.ndarray           # (n_ticks, n_rooms) SPOT heater duty over the tick
    t_out_c: np.ndarray               # (n_ticks,) outdoor temperature used by the plant
    power_kw: np.ndarray              # (n_ticks,) total power over the tick (Eq. 8)
    heating_kw: np.ndarray
    cooling_kw: np.ndarray
    fan_kw: np.ndarray
    spot_heater_kw: np.ndarray
    supply_temp_c: np.ndarray         # (n_ticks,) applied u
    recirc_fraction: np.ndarray       # (n_ticks,)
    room_flow_m3_s: np.ndarray        # (n_ticks, n_rooms) applied flow into each room
    # predicted occupancy the controller received: forecast tick -> (n_rooms, horizon) at 10-min steps
    predicted_occupancy: dict[int, np.ndarray] = field(default_factory=dict)
    forecast_step_s: int = 600
    controller_status: list[tuple[int, str, float]] = field(default_factory=list)  # (tick, status, slack K)
    errors: list[tuple[int, str, str]] = field(default_factory=list)  # (tick, topic, reason)
    complete: bool = True             # False if the recording ended before the run's last tick
    # the 30-s predicted occupancy (from the daily occupancy/day-plan records), (n_ticks, n_rooms);
    # None for recordings without it
    predicted_occupied: np.ndarray | None = None
    # wall-clock pacing: the coordinator's last clock/pacing report (speed, ticks_done, late_ticks,
    # max_late_s, behind_s, final); None for a run on logical time
    pacing: dict[str, float] | None = None

    @property
    def n_ticks(self) -> int:
        return int(self.sim_time_s.shape[0])

    @property
    def n_days(self) -> float:
        return self.n_ticks * self.tick_s / 86400.0
