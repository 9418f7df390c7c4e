"""Name -> controller declaration. Each controller declares, in one place, what it reads of an
``Observation`` (``consumes``) and which scenario options it accepts (``options``), so that

* ``thermalsim validate`` rejects an unknown option before anything runs (no Pyomo import);
* a campaign can tell, from the declaration alone, whether a run's result can depend on the
  injected occupancy error (a controller that does not consume ``occupancy_forecast`` cannot).

The MPC controllers are built lazily (the Pyomo import is slow).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from thermalsim.control.base import Controller, ControllerContext, Observation
from thermalsim.control.mpc.options import MPC_OPTIONS, mpc_option_error

#: every field of an Observation (what a controller may declare it consumes)
OBSERVATION_FIELDS: frozenset[str] = frozenset(f.name for f in dataclasses.fields(Observation))
#: the fields that carry a *forecast*: the error sources a campaign injects
FORECAST_FIELDS: frozenset[str] = frozenset({"occupancy_forecast", "weather_forecast_c"})
_ALWAYS = frozenset({"tick", "sim_time_s", "local_time", "previous"})


@dataclass(frozen=True)
class ControllerSpec:
    """One central controller: its name, what it reads and which options it accepts."""

    name: str
    description: str
    factory: Callable[[ControllerContext], Controller]
    consumes: frozenset[str]                 # Observation fields the controller reads
    options: Mapping[str, str] = dataclasses.field(default_factory=dict)   # option -> description
    #: why a value is not acceptable for an option (None if it is); None: values are not checked here
    option_error: Callable[[str, Any], str | None] | None = None

    def __post_init__(self) -> None:
        unknown = self.consumes - OBSERVATION_FIELDS
        if unknown:
            raise ValueError(f"controller {self.name!r} declares unknown Observation fields {sorted(unknown)}")

    def reads_forecast(self, field_name: str) -> bool:
        """True if the controller's decisions can depend on this forecast field."""
        return field_name in self.consumes

    def unknown_options(self, options: Mapping[str, Any]) -> list[str]:
        return sorted(set(options) - set(self.options))


def _schedule(variant: str) -> Callable[[ControllerContext], Controller]:
    def make(ctx: ControllerContext) -> Controller:
        from thermalsim.control.schedule import ScheduleController
        return ScheduleController(ctx, variant)
    return make


def _reactive(ctx: ControllerContext) -> Controller:
    from thermalsim.control.reactive import ReactiveController
    return ReactiveController(ctx)


def _mpc(spot_aware: bool) -> Callable[[ControllerContext], Controller]:
    def make(ctx: ControllerContext) -> Controller:
        from thermalsim.control.mpc import make_mpc_controller
        return make_mpc_controller(ctx, spot_aware=spot_aware)
    return make


_TEMPS = frozenset({"t_oc_c", "t_un_c"})
_MEASURED_OCC = frozenset({"occupied_now", "occupied_recent"})

SPECS: dict[str, ControllerSpec] = {s.name: s for s in (
    ControllerSpec("schedule", "paper §3.1: on 09:00-18:00, fixed u, r and flows", _schedule("paper"),
                   _ALWAYS | _TEMPS),
    ControllerSpec("schedule-original", "the original code's default: 24 h at u = 30 degC, 0.05 m3/s per zone",
                   _schedule("original"), _ALWAYS | _TEMPS),
    ControllerSpec("schedule-setback", "the paper's set-back: fixed schedule that keeps the room limits",
                   _schedule("setback"), _ALWAYS | _TEMPS),
    ControllerSpec("reactive", "after Ardakanian et al. 2016: serves rooms measured occupied",
                   _reactive, _ALWAYS | _TEMPS | _MEASURED_OCC | {"t_out_now_c"}),
    ControllerSpec("mpc-ns", "MPC without SPOT (paper §3.3), Pyomo + HiGHS", _mpc(False),
                   OBSERVATION_FIELDS, MPC_OPTIONS, mpc_option_error),
    ControllerSpec("mpc-sa", "SPOT-aware MPC (paper §3.4), Pyomo + HiGHS", _mpc(True),
                   OBSERVATION_FIELDS, MPC_OPTIONS, mpc_option_error),
)}

#: name -> factory (kept for callers that only build controllers)
CONTROLLERS: dict[str, Callable[[ControllerContext], Controller]] = {n: s.factory for n, s in SPECS.items()}


def controller_spec(name: str) -> ControllerSpec:
    try:
        return SPECS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; known: {sorted(SPECS)}") from None


def make_controller(name: str, ctx: ControllerContext) -> Controller:
    return controller_spec(name).factory(ctx)


def restrict_observation(obs: Observation, spec: ControllerSpec) -> Observation:
    """The observation as the controller declared it reads it: every field it does not
    consume is replaced by None, so a controller that reads an undeclared field fails loudly
    (and a campaign may rely on the declaration to share runs, thermalsim/campaign/plan.py)."""
    hidden: dict[str, Any] = {f: None for f in OBSERVATION_FIELDS - spec.consumes - _ALWAYS}
    return dataclasses.replace(obs, **hidden) if hidden else obs
