"""KPIs of a run while its messages stream: no recording is read back.

:class:`StreamingKpis` is an observer ``(topic_suffix, decoded_msg) -> None`` (the hook of
``thermalsim.runtime.inprocess.run_inprocess``). It keeps the current ticks' values (room
states, actual occupancy, SPOT commands, AHU state - the same fields
``thermalsim.recording.reader.load_run`` takes from a recording, and the controller's command
statuses), hands every complete run of
ticks to a :class:`~thermalsim.metrics.kpis.KpiAccumulator` as a RunData slice and forgets
them. Because the accumulator's sums do not depend on how a run is sliced, the result equals,
bit for bit, the KPIs ``thermalsim replay`` computes from the recording of the same run
(tests/metrics/test_streaming_kpis.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from thermalsim.metrics.kpis import KpiAccumulator
from thermalsim.recording.rundata import RunData

__all__ = ["StreamingKpis", "RunInfo"]


@dataclass(frozen=True)
class RunInfo:
    """What the stream needs to know about the run before the first message."""

    run_id: str
    n_ticks: int
    tick_s: int
    room_ids: tuple[str, ...]
    start_date: str                 # ISO date of tick 0 (warm-up days included)
    season: str
    t_low_c: float                  # still-air comfort band [degC]
    t_high_c: float
    pmv_low: float                  # its PMV bounds (Eq. 11 at v_a = 0) [-]
    pmv_high: float
    spot_enabled: bool


@dataclass
class _Tick:
    t_oc: Any = None
    t_un: Any = None
    occupied: Any = None
    ahu: Any = None
    command: tuple[int, str, float] | None = None     # (tick, status, comfort slack) of an AhuCommand
    spot: dict[str, Any] = field(default_factory=dict)


class StreamingKpis:
    """Observer that feeds a run's messages into a KPI accumulator as they arrive.

    Parameters
    ----------
    info : the run's identity, rooms, band and whether SPOT agents run
    accumulator : the KPI accumulator to feed (its ``result()`` is the run's KPIs)
    batch_ticks : complete ticks handed over at once (any value gives the same KPIs)
    """

    def __init__(self, info: RunInfo, accumulator: KpiAccumulator, *, batch_ticks: int = 1440):
        self.info = info
        self.acc = accumulator
        self.batch_ticks = int(batch_ticks)
        self._ticks: dict[int, _Tick] = {}
        self._next = 0                    # first tick not yet handed over
        self._ready = 0                   # ticks [_next, _ready) are complete
        self.last_ahu_tick = -1
        self.n_messages = 0
        self.n_error_reports = 0          # ErrorReport messages (a service rejected something)
        self.n_fallback_decisions = 0     # decisions not of the controller's current plan (status != ok)
        self.n_controller_faults = 0      # ... because the controller raised (status fallback-schedule)
        self._room_index = {r: i for i, r in enumerate(info.room_ids)}

    # -- observer ------------------------------------------------------------------------------
    def __call__(self, suffix: str, msg: Any) -> None:
        name = getattr(type(msg), "SCHEMA_NAME", "")
        k = int(getattr(msg, "tick", -1))
        if name == "thermalsim.ErrorReport":
            self.n_error_reports += 1
        elif name == "thermalsim.AhuCommand" and getattr(msg, "status", "ok") != "ok":
            self.n_fallback_decisions += 1
            self.n_controller_faults += msg.status == "fallback-schedule"
        if k < 0 or k >= self.info.n_ticks or k < self._next:
            return
        self.n_messages += 1
        if name == "thermalsim.RoomStates":
            t = self._ticks.setdefault(k, _Tick())
            t.t_oc, t.t_un = msg.t_oc_c, msg.t_un_c
        elif name == "thermalsim.OccupancyActual":
            self._ticks.setdefault(k, _Tick()).occupied = msg.occupied
        elif name == "thermalsim.SpotCommand":
            self._ticks.setdefault(k, _Tick()).spot[msg.room_id] = msg
        elif name == "thermalsim.AhuCommand":
            self._ticks.setdefault(k, _Tick()).command = (k, msg.status, msg.comfort_slack_k)
            return
        elif name == "thermalsim.AhuState":
            self._ticks.setdefault(k, _Tick()).ahu = msg
            self.last_ahu_tick = max(self.last_ahu_tick, k)
        else:
            return
        self._hand_over(final=False)

    def _complete(self, t: _Tick | None) -> bool:
        if t is None or t.t_oc is None or t.occupied is None or t.ahu is None:
            return False
        return not self.info.spot_enabled or len(t.spot) == len(self.info.room_ids)

    def _hand_over(self, *, final: bool) -> None:
        end = self._next
        if final:
            end = self.last_ahu_tick + 1        # as the reader: ticks up to the last AHU state
        else:
            while self._complete(self._ticks.get(self._ready)):
                self._ready += 1
            end = self._ready
            if end - self._next < self.batch_ticks:
                return
        if end > self._next:
            ticks = list(range(self._next, end))
            self.acc.update(self._slice(ticks))
            for k in ticks:
                self._ticks.pop(k, None)
            self._next = end
            self._ready = max(self._ready, end)

    def _slice(self, ticks: Sequence[int]) -> RunData:
        """The ticks as a RunData slice, with the reader's fill values for anything missing."""
        info = self.info
        n, nr = len(ticks), len(info.room_ids)
        t_oc, t_un = np.full((n, nr), np.nan), np.full((n, nr), np.nan)
        occ = np.zeros((n, nr), dtype=np.uint8)
        fan, heat = np.zeros((n, nr)), np.zeros((n, nr))
        per_tick = np.full((n, 8), np.nan)
        flows = np.full((n, nr), np.nan)
        status: list[tuple[int, str, float]] = []
        for i, k in enumerate(ticks):
            t = self._ticks.get(k, _Tick())
            if t.command is not None:
                status.append(t.command)
            if t.t_oc is not None:
                t_oc[i], t_un[i] = t.t_oc, t.t_un
            if t.occupied is not None:
                occ[i] = t.occupied
            for room, cmd in t.spot.items():
                j = self._room_index[room]
                fan[i, j], heat[i, j] = cmd.fan_speed_m_s, cmd.heater_duty
            a = t.ahu
            if a is not None:
                per_tick[i] = (a.t_out_c, a.power_kw, a.heating_kw, a.cooling_kw, a.fan_kw, a.spot_heater_kw,
                               a.supply_temp_c, a.recirc_fraction)
                flows[i] = a.room_flow_m3_s
        return RunData(
            run_id=info.run_id, metadata={}, tick_s=info.tick_s, room_ids=info.room_ids,
            start_date=info.start_date, season=info.season,
            pmv_low=np.full(nr, info.pmv_low), pmv_high=np.full(nr, info.pmv_high),
            t_low_c=np.full(nr, info.t_low_c), t_high_c=np.full(nr, info.t_high_c),
            sim_time_s=np.asarray(ticks, dtype=np.int64) * info.tick_s,
            t_oc_c=t_oc, t_un_c=t_un, occupied=occ, fan_speed_m_s=fan, heater_duty=heat,
            t_out_c=per_tick[:, 0], power_kw=per_tick[:, 1], heating_kw=per_tick[:, 2], cooling_kw=per_tick[:, 3],
            fan_kw=per_tick[:, 4], spot_heater_kw=per_tick[:, 5], supply_temp_c=per_tick[:, 6],
            recirc_fraction=per_tick[:, 7], room_flow_m3_s=flows, controller_status=status,
        )

    # -- end -------------------------------------------------------------------------------------
    def finish(self) -> KpiAccumulator:
        """Hand over the remaining ticks (up to the last AHU state); returns the accumulator."""
        self._hand_over(final=True)
        self._ticks.clear()
        return self.acc

    @property
    def n_ticks_seen(self) -> int:
        """Ticks handed to the accumulator so far."""
        return self._next

    def complete(self) -> bool:
        """True once every tick of the run has been handed over."""
        return self._next == self.info.n_ticks
