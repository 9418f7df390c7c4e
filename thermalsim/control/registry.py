"""Name -> controller factory. The MPC controllers register lazily (Pyomo import is slow)."""
from __future__ import annotations

from typing import Callable

from thermalsim.control.base import Controller, ControllerContext


def _schedule(ctx: ControllerContext) -> Controller:
    from thermalsim.control.schedule import ScheduleController
    return ScheduleController(ctx, "paper")


def _schedule_original(ctx: ControllerContext) -> Controller:
    from thermalsim.control.schedule import ScheduleController
    return ScheduleController(ctx, "original")


def _schedule_setback(ctx: ControllerContext) -> Controller:
    from thermalsim.control.schedule import ScheduleController
    return ScheduleController(ctx, "setback")


def _reactive(ctx: ControllerContext) -> Controller:
    from thermalsim.control.reactive import ReactiveController
    return ReactiveController(ctx)


def _mpc_ns(ctx: ControllerContext) -> Controller:
    from thermalsim.control.mpc import make_mpc_controller
    return make_mpc_controller(ctx, spot_aware=False)


def _mpc_sa(ctx: ControllerContext) -> Controller:
    from thermalsim.control.mpc import make_mpc_controller
    return make_mpc_controller(ctx, spot_aware=True)


CONTROLLERS: dict[str, Callable[[ControllerContext], Controller]] = {
    "schedule": _schedule,
    "schedule-original": _schedule_original,
    "schedule-setback": _schedule_setback,
    "reactive": _reactive,
    "mpc-ns": _mpc_ns,
    "mpc-sa": _mpc_sa,
}


def make_controller(name: str, ctx: ControllerContext) -> Controller:
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {sorted(CONTROLLERS)}")
    return CONTROLLERS[name](ctx)
