"""Run-scoped topic keys. Every key starts with ``thermalsim/<run_id>/`` so two runs on one
machine never mix. Who publishes which topic, at which rate, and who reads it, is declared by
the services (thermalsim.runtime.declare) and tabled in docs/causality.md."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from thermalsim.protocols import messages as m

PREFIX = "thermalsim"

#: topic suffix (with {room} / {service} placeholders) -> message type
TOPIC_TYPES: dict[str, type] = {
    "clock/grant": m.Grant,
    "clock/control": m.RunControl,
    "clock/pacing": m.PacingReport,        # wall-clock pacing: machine-dependent, skipped by identity checks
    "svc/{service}/ready": m.ServiceReady,
    "svc/{service}/progress": m.Progress,
    "svc/{service}/error": m.ErrorReport,
    "weather/actual": m.WeatherActual,
    "weather/forecast": m.WeatherForecast,
    "occupancy/actual": m.OccupancyActual,
    "occupancy/forecast": m.OccupancyForecast,
    "occupancy/day-plan": m.OccupancyDayPlan,
    "plant/rooms": m.RoomStates,
    "plant/state": m.PlantState,
    "plant/ahu": m.AhuState,
    "control/ahu": m.AhuCommand,
    "spot/{room}/command": m.SpotCommand,
    "diag/{service}": m.Diagnostics,       # machine-dependent timings: skipped by identity checks
}

#: topic prefixes whose content depends on the machine (wall clock), never on the scenario
DIAGNOSTIC_PREFIXES: tuple[str, ...] = ("diag/", "clock/pacing")


@lru_cache(maxsize=4096)
def topic_type(suffix: str) -> type:
    """Message type carried by a topic suffix (e.g. 'spot/room1/command'); KeyError if none."""
    parts = suffix.split("/")
    for pattern, cls in TOPIC_TYPES.items():
        pp = pattern.split("/")
        if len(pp) == len(parts) and all(a == b or (a.startswith("{") and b) for a, b in zip(pp, parts)):
            return cls
    raise KeyError(f"no message type for topic {suffix!r}")


def _valid_segment(s: str) -> str:
    if not s or any(c in s for c in "/*$?#") :
        raise ValueError(f"invalid key segment {s!r}")
    return s


@dataclass(frozen=True)
class Topics:
    """Key expressions of one run."""

    run_id: str

    def __post_init__(self) -> None:
        _valid_segment(self.run_id)

    @property
    def root(self) -> str:
        return f"{PREFIX}/{self.run_id}"

    def key(self, suffix: str) -> str:
        return f"{self.root}/{suffix}"

    def suffix(self, key: str) -> str:
        if not key.startswith(self.root + "/"):
            raise ValueError(f"key {key!r} is not in run {self.run_id!r}")
        return key[len(self.root) + 1:]

    @property
    def all(self) -> str:
        return f"{self.root}/**"

    def alive(self, service: str) -> str:
        return f"{self.root}/alive/{_valid_segment(service)}"

    @property
    def alive_all(self) -> str:
        return f"{self.root}/alive/*"

    grant = property(lambda self: self.key("clock/grant"))
    control = property(lambda self: self.key("clock/control"))
    weather_actual = property(lambda self: self.key("weather/actual"))
    weather_forecast = property(lambda self: self.key("weather/forecast"))
    occupancy_actual = property(lambda self: self.key("occupancy/actual"))
    occupancy_forecast = property(lambda self: self.key("occupancy/forecast"))
    plant_rooms = property(lambda self: self.key("plant/rooms"))
    plant_ahu = property(lambda self: self.key("plant/ahu"))
    control_ahu = property(lambda self: self.key("control/ahu"))

    def spot(self, room: str) -> str:
        return self.key(f"spot/{_valid_segment(room)}/command")

    def ready(self, service: str) -> str:
        return self.key(f"svc/{_valid_segment(service)}/ready")

    def progress(self, service: str) -> str:
        return self.key(f"svc/{_valid_segment(service)}/progress")

    def error(self, service: str) -> str:
        return self.key(f"svc/{_valid_segment(service)}/error")
