"""Which services a scenario runs, and how each core is built (shared by both run modes)."""
from __future__ import annotations

from pathlib import Path

from thermalsim.runtime.core import ServiceCore
from thermalsim.scenario import Scenario

COORDINATOR = "coordinator"


def service_names(sc: Scenario) -> list[str]:
    """Every service of the run except the coordinator, in a fixed order."""
    names = ["weather", "occupancy", "plant", "controller"]
    if sc.spot_enabled:
        names += [f"spot-{r}" for r in sc.rooms]
    names.append("logger")
    return names


def service_module(name: str) -> str:
    """The module run with ``python -m`` for a service."""
    if name.startswith("spot-"):
        return "thermalsim.services.spot"
    return f"thermalsim.services.{name}"


def make_core(name: str, sc: Scenario, run_id: str, out_path: str | Path | None = None) -> ServiceCore:
    if name == "weather":
        from thermalsim.services.weather.core import WeatherCore
        return WeatherCore(sc, run_id)
    if name == "occupancy":
        from thermalsim.services.occupancy.core import OccupancyCore
        return OccupancyCore(sc, run_id)
    if name == "plant":
        from thermalsim.services.plant.core import PlantCore
        return PlantCore(sc, run_id)
    if name == "controller":
        from thermalsim.services.controller.core import ControllerCore
        return ControllerCore(sc, run_id)
    if name.startswith("spot-"):
        from thermalsim.services.spot.core import SpotCore
        return SpotCore(sc, run_id, name[len("spot-"):])
    if name == "logger":
        from thermalsim.services.logger.core import LoggerCore
        if out_path is None:
            raise ValueError("the logger needs an output path")
        return LoggerCore(sc, run_id, out_path, service_names(sc))
    raise ValueError(f"unknown service {name!r}")
