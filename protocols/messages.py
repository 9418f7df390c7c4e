"""Message types. Every message carries the header (run_id, tick, sim_time_s, source).

Time: ``tick`` is the integer 30-s step index since the run start; ``sim_time_s`` = tick * 30
is seconds since the run's start instant (local midnight of the first simulated day). The
validity of each message is stated in its docstring and in docs/causality.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from thermalsim.protocols.codec import ProtocolError, register

__all__ = [
    "Header", "Grant", "RunControl", "ServiceReady", "Progress", "WeatherActual", "WeatherForecast",
    "OccupancyActual", "OccupancyForecast", "OccupancyDayPlan", "RoomStates", "PlantState", "AhuCommand", "AhuState",
    "SpotCommand",
    "ErrorReport", "Diagnostics", "PacingReport", "PROTOCOL_VERSION",
]

#: Bumped on any incompatible change of any message; services refuse to join a run of another.
PROTOCOL_VERSION = "3"


def F(unit: str = "", minimum: float | None = None, maximum: float | None = None, description: str = "",
      choices: tuple[str, ...] | None = None) -> Any:
    meta: dict[str, Any] = {"unit": unit, "description": description}
    if minimum is not None:
        meta["minimum"] = minimum
    if maximum is not None:
        meta["maximum"] = maximum
    if choices is not None:
        meta["choices"] = choices
    return field(metadata=meta)


def _same_length(schema: str, names: tuple[str, ...], *arrays: tuple[str, tuple]) -> None:
    for fname, arr in arrays:
        if len(arr) != len(names):
            raise ProtocolError(schema, fname, f"has {len(arr)} entries but room_ids has {len(names)}")


@dataclass(frozen=True)
class Header:
    run_id: str = F(description="run identifier; topics are scoped by it")
    tick: int = F("tick", 0, None, "30-s step index since run start")
    sim_time_s: int = F("s", 0, None, "simulated seconds since run start")
    source: str = F(description="publishing service name")


@register
@dataclass(frozen=True)
class Grant(Header):
    """Coordinator: services may compute and publish every tick below ``until_tick``.

    The window that bounds how far any service runs ahead of the slowest one (flow control
    only: a grant never changes a value, docs/causality.md). ``tick`` is the slowest service's
    progress when the grant was issued."""

    SCHEMA_NAME = "thermalsim.Grant"
    SCHEMA_VERSION = 1
    until_tick: int = F("tick", 0, None, "first tick not yet granted")
    n_ticks: int = F("tick", 1, None, "total ticks in the run")


@register
@dataclass(frozen=True)
class RunControl(Header):
    """Run lifecycle: start (all services present), stop (normal end), abort (a failure)."""

    SCHEMA_NAME = "thermalsim.RunControl"
    SCHEMA_VERSION = 1
    kind: str = F(choices=("start", "stop", "abort"))
    reason: str = F(description="human-readable reason")


@register
@dataclass(frozen=True)
class ServiceReady(Header):
    """A service has declared all its subscriptions and sees every peer it publishes to."""

    SCHEMA_NAME = "thermalsim.ServiceReady"
    SCHEMA_VERSION = 2
    role: str = F(description="service role, e.g. plant, spot")
    protocol_version: str = F(description="PROTOCOL_VERSION of the service")
    declaration: str = F(description="digest of the run's service declarations as this service built them")


@register
@dataclass(frozen=True)
class Progress(Header):
    """A service has completed every tick below ``next_tick`` (flow control and stall
    diagnosis; not recorded; ``tick`` is ``max(next_tick - 1, 0)``). ``waiting_for`` lists the
    inputs of ``next_tick`` still missing when the service reports because it is blocked
    (empty in the periodic reports and when it waits for the coordinator's grant)."""

    SCHEMA_NAME = "thermalsim.Progress"
    SCHEMA_VERSION = 2
    next_tick: int = F("tick", 0, None, "first tick not yet completed (0: none completed)")
    waiting_for: str = F(description="topic suffixes of missing next-tick inputs, comma-separated ('' if none)")
    blocked_s: float = F("s", 0.0, None, "wall-clock seconds blocked on them (diagnostics only)")


@register
@dataclass(frozen=True)
class WeatherActual(Header):
    """Outdoor temperature the plant uses over [t_k, t_k + 30 s) (interpolated from hourly)."""

    SCHEMA_NAME = "thermalsim.WeatherActual"
    SCHEMA_VERSION = 1
    t_out_c: float = F("degC", -70.0, 60.0, "outdoor dry-bulb temperature")


@register
@dataclass(frozen=True)
class WeatherForecast(Header):
    """Outdoor-temperature forecast for the controller's horizon, one value per ``step_s``
    interval starting at sim_time_s (mean over the interval). Valid until the next forecast."""

    SCHEMA_NAME = "thermalsim.WeatherForecast"
    SCHEMA_VERSION = 1
    step_s: int = F("s", 1, None, "forecast interval")
    t_out_c: tuple[float, ...] = F("degC", -80.0, 70.0, "forecast outdoor temperature per interval")
    uncertainty: str = F(description="forecast-error level", choices=("none", "low", "medium", "high"))


@register
@dataclass(frozen=True)
class OccupancyActual(Header):
    """Actual occupancy of each room over [t_k, t_k + 30 s) (0/1)."""

    SCHEMA_NAME = "thermalsim.OccupancyActual"
    SCHEMA_VERSION = 1
    room_ids: tuple[str, ...] = F(description="rooms, in building order")
    occupied: tuple[int, ...] = F("", 0, 1, "1 if occupied")

    def check(self) -> None:
        _same_length(self.SCHEMA_NAME, self.room_ids, ("occupied", self.occupied))


@register
@dataclass(frozen=True)
class OccupancyForecast(Header):
    """Predicted occupancy for the MPC horizon: occupied[room][step] for 10-min steps from
    sim_time_s (a step is unoccupied only if all its 30-s samples are). Valid until the next."""

    SCHEMA_NAME = "thermalsim.OccupancyForecast"
    SCHEMA_VERSION = 1
    step_s: int = F("s", 1, None, "forecast interval")
    room_ids: tuple[str, ...] = F(description="rooms, in building order")
    occupied: tuple[tuple[int, ...], ...] = F("", 0, 1, "predicted occupancy per room and interval")
    error_pct: float = F("%", 0.0, 100.0, "injected error level")
    pattern: int = F("", -1, None, "erroneous-pattern index (-1: perfect prediction)")

    def check(self) -> None:
        _same_length(self.SCHEMA_NAME, self.room_ids, ("occupied", self.occupied))
        if len({len(r) for r in self.occupied}) > 1:
            raise ProtocolError(self.SCHEMA_NAME, "occupied", "rows have different lengths")


@register
@dataclass(frozen=True)
class OccupancyDayPlan(Header):
    """Published at each simulated midnight: the day's predicted 30-s occupancy string of every
    room and where it came from, so a recording alone lets the analyser recompute the
    injected error (normalised Hamming distance to the actual string, paper §4.2)."""

    SCHEMA_NAME = "thermalsim.OccupancyDayPlan"
    SCHEMA_VERSION = 1
    day: int = F("day", 0, None, "day index in the run")
    room_ids: tuple[str, ...] = F(description="rooms, in building order")
    predicted: tuple[tuple[int, ...], ...] = F("", 0, 1, "predicted occupancy per room, 2880 samples of 30 s")
    actual_source: tuple[str, ...] = F(description="data set / date of each room's actual string")
    predicted_source: tuple[str, ...] = F(description="data set / date (or generated) of each prediction")
    target_error_pct: float = F("%", 0.0, 100.0, "requested error level")
    achieved_error_pct: tuple[float, ...] = F("%", 0.0, 100.0, "distance prediction -> actual per room")

    def check(self) -> None:
        _same_length(self.SCHEMA_NAME, self.room_ids, ("predicted", self.predicted),
                     ("actual_source", self.actual_source), ("predicted_source", self.predicted_source),
                     ("achieved_error_pct", self.achieved_error_pct))
        if any(len(r) != 2880 for r in self.predicted):
            raise ProtocolError(self.SCHEMA_NAME, "predicted", "each row must have 2880 samples")


@register
@dataclass(frozen=True)
class RoomStates(Header):
    """What the building's sensors read at the instant t_k (start of tick k), per room.

    Measurements only: the room-air thermostat (``t_un_c``, the unoccupied region), the
    occupied-zone sensor at the desk (``t_oc_c``, e.g. on the SPOT device) and the return-air
    temperature. A controller that needs the model's internal state estimates it
    (thermalsim.control.estimator); the plant's own state travels on ``plant/state``."""

    SCHEMA_NAME = "thermalsim.RoomStates"
    SCHEMA_VERSION = 2
    room_ids: tuple[str, ...] = F(description="rooms, in building order")
    t_oc_c: tuple[float, ...] = F("degC", -60.0, 90.0, "occupied-zone (desk) temperature")
    t_un_c: tuple[float, ...] = F("degC", -60.0, 90.0, "room-air (unoccupied-region) temperature")
    t_return_c: float = F("degC", -60.0, 90.0, "return-air temperature")

    def check(self) -> None:
        _same_length(self.SCHEMA_NAME, self.room_ids, ("t_oc_c", self.t_oc_c), ("t_un_c", self.t_un_c))


@register
@dataclass(frozen=True)
class PlantState(Header):
    """The simulated plant's internal state at t_k (no building can measure it): recorded so
    that a recording alone lets a test re-derive every plant step (docs/causality.md). No
    controller reads it."""

    SCHEMA_NAME = "thermalsim.PlantState"
    SCHEMA_VERSION = 1
    room_ids: tuple[str, ...] = F(description="rooms, in building order")
    t_base_c: tuple[float, ...] = F("degC", -60.0, 90.0, "integrated model state (T_un, or T_hv in literal form)")
    delta_k: tuple[float, ...] = F("K", -50.0, 50.0, "occupied-region offset Delta")
    model: str = F(choices=("single-region", "two-region-conserving", "two-region-literal"))

    def check(self) -> None:
        _same_length(self.SCHEMA_NAME, self.room_ids, ("t_base_c", self.t_base_c), ("delta_k", self.delta_k))


@register
@dataclass(frozen=True)
class AhuCommand(Header):
    """Central controller command, applied by the plant from tick k for ``valid_ticks`` ticks.

    ``room_flow_m3_s`` is the flow into each room; with an equal-split VAV all rooms of a zone
    carry the same value. ``planned_*`` hold the SPOT-aware MPC's plan for the first interval
    (empty for other controllers); the SPOT agents act on their own.
    """

    SCHEMA_NAME = "thermalsim.AhuCommand"
    SCHEMA_VERSION = 1
    controller: str = F(description="controller name")
    supply_temp_c: float = F("degC", 0.0, 60.0, "supply-air temperature u")
    recirc_fraction: float = F("", 0.0, 1.0, "recirculated fraction r")
    room_ids: tuple[str, ...] = F(description="rooms, in building order")
    room_flow_m3_s: tuple[float, ...] = F("m3/s", 0.0, 20.0, "supply flow into each room")
    valid_ticks: int = F("tick", 1, None, "ticks this command holds")
    status: str = F(description="ok; wallclock-guard (a solver's wall-clock safety net stopped it: machine-dependent);"
                                " or the fallback taken",
                    choices=("ok", "wallclock-guard", "fallback-shifted", "fallback-schedule"))
    comfort_slack_k: float = F("K", 0.0, None, "largest comfort-constraint slack in the plan")
    planned_heater_duty: tuple[float, ...] = F("", 0.0, 1.0, "SA plan: heater duty per room (first step)")
    planned_fan_effect_pmv: tuple[float, ...] = F("", 0.0, 1.0, "SA plan: fan cooling effect per room (first step)")
    note: str = F(description="solver status or rule that produced the command")

    def check(self) -> None:
        _same_length(self.SCHEMA_NAME, self.room_ids, ("room_flow_m3_s", self.room_flow_m3_s))
        for name in ("planned_heater_duty", "planned_fan_effect_pmv"):
            arr = getattr(self, name)
            if arr and len(arr) != len(self.room_ids):
                raise ProtocolError(self.SCHEMA_NAME, name, f"has {len(arr)} entries, expected 0 or {len(self.room_ids)}")


@register
@dataclass(frozen=True)
class AhuState(Header):
    """What the AHU actually did over [t_k, t_k + 30 s) and its power (Eq. 8)."""

    SCHEMA_NAME = "thermalsim.AhuState"
    SCHEMA_VERSION = 1
    supply_temp_c: float = F("degC", 0.0, 60.0, "applied supply temperature")
    recirc_fraction: float = F("", 0.0, 1.0, "applied recirculated fraction")
    room_flow_m3_s: tuple[float, ...] = F("m3/s", 0.0, 20.0, "applied flow into each room")
    total_flow_m3_s: float = F("m3/s", 0.0, None, "total supply flow V")
    t_out_c: float = F("degC", -70.0, 60.0, "outdoor temperature used")
    t_mixed_c: float = F("degC", -70.0, 90.0, "mixed-air temperature")
    t_coil_c: float = F("degC", -70.0, 90.0, "cooling-coil leaving temperature")
    heating_kw: float = F("kW", 0.0, None, "heating-coil power")
    cooling_kw: float = F("kW", 0.0, None, "cooling-coil power")
    fan_kw: float = F("kW", 0.0, None, "supply-fan power")
    spot_heater_kw: float = F("kW", 0.0, None, "SPOT heater power (all rooms)")
    power_kw: float = F("kW", 0.0, None, "total power P (Eq. 8)")
    clipped: str = F(description="which commanded values were clipped to equipment limits ('' if none)")


@register
@dataclass(frozen=True)
class SpotCommand(Header):
    """A room's SPOT device over [t_k, t_k + 30 s): fan air speed and heater duty."""

    SCHEMA_NAME = "thermalsim.SpotCommand"
    SCHEMA_VERSION = 1
    room_id: str = F(description="room of this SPOT device")
    fan_speed_m_s: float = F("m/s", 0.0, 1.25, "air speed at the occupant")
    heater_duty: float = F("", 0.0, 1.0, "heater duty cycle")
    mode: str = F(choices=("off", "fan", "heater"))


@register
@dataclass(frozen=True)
class ErrorReport(Header):
    """A service rejected a message (or hit a recoverable fault) and kept running."""

    SCHEMA_NAME = "thermalsim.ErrorReport"
    SCHEMA_VERSION = 1
    topic: str = F(description="key expression the bad message arrived on")
    reason: str = F(description="what was wrong, naming the field")


@register
@dataclass(frozen=True)
class Diagnostics(Header):
    """Wall-clock and CPU figures of a service's work for tick k (e.g. one MPC solve).

    Diagnostics only: these numbers depend on the machine and its load, so they never feed a
    result, and recording-identity checks skip the ``diag/`` topics (docs/causality.md).
    """

    SCHEMA_NAME = "thermalsim.Diagnostics"
    SCHEMA_VERSION = 1
    wall_ms: float = F("ms", 0.0, None, "wall-clock time of the work")
    cpu_ms: float = F("ms", 0.0, None, "CPU time of the work (this process)")
    detail: str = F(description="what was timed, free text")


@register
@dataclass(frozen=True)
class PacingReport(Header):
    """Coordinator, wall-clock pacing only: how the run kept up with the wall clock so far.

    Tick k is due to start ``k * 30 s / speed`` after the run's start; it is *late* when the
    run completes it more than one tick period after its end. Machine-dependent (recorded, and
    skipped by identity checks like ``diag/``): published every simulated hour and at the end."""

    SCHEMA_NAME = "thermalsim.PacingReport"
    SCHEMA_VERSION = 1
    speed: float = F("", 0.0, None, "simulated seconds per wall-clock second")
    ticks_done: int = F("tick", 0, None, "ticks completed by every service so far")
    late_ticks: int = F("tick", 0, None, "ticks completed more than one tick period after their end")
    max_late_s: float = F("s", 0.0, None, "largest lateness past a tick's end (wall clock)")
    behind_s: float = F("s", None, None, "how far the run is behind the wall clock now (negative: ahead)")
    final: bool = F(description="the run's last report")
