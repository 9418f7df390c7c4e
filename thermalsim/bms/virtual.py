"""A virtual BACnet building: the project's plant kernel behind a real BACnet/IP device.

``thermalsim virtual-building SCENARIO`` starts a bacpypes3 device on 127.0.0.1 (a
non-default port, from the point map or ``--port``) whose objects are the scenario's point map:
every reading an analog input (read-only unless out of service, as BACnet defines), every
command a commandable analog value or output with the 16-level priority array and its
relinquish default (the building's own control when nobody commands), and the clock
(``clock.sim_epoch_s``, a largeAnalogValue). Nothing moves until the clock is written: the
value is the Unix time of tick 0, and from then on the building integrates tick k with
``thermalsim.physics.plant.plant_tick`` at wall time ``epoch + (k + 1) * 30 s / speed``,
using the present values of its command objects at that instant, the scenario's actual
occupancy and outdoor temperature of tick k (the same data the occupancy and weather services
publish), and updates its readings: the state at t_(k+1), what the AHU did over tick k and
its power. ``clock.sim_time_s`` shows the simulated time of the state on display, so a client
can tell a fresh reading from a stale one. A late wake-up (more than one tick behind the wall
clock) is counted and logged. Writing the clock again restarts the day from tick 0.

Fault injection (tests): set an input's ``outOfService`` and write its ``presentValue``,
as BACnet allows; the building stops updating that object until it is back in service.
"""
from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from thermalsim.bms.bacnet import bacnet_args
from thermalsim.bms.pointmap import Point, PointMap
from thermalsim.physics.plant import (
    IDLE_RECIRC_FRACTION, IDLE_ROOM_FLOW_M3_S, IDLE_SUPPLY_TEMP_C, PlantInputs, clip_command, measure, plant_tick,
)
from thermalsim.physics.thermal import RoomState
from thermalsim.scenario import TICK_S, TICKS_PER_DAY, Scenario

log = logging.getLogger("thermalsim.virtual_building")

#: what the building's own control does with a command point nobody commands (relinquish
#: defaults, bus units): the idle equipment of thermalsim.physics.plant (HVAC off), SPOT off
RELINQUISH_DEFAULTS: dict[str, float] = {
    "ahu.supply_temp_sp_c": IDLE_SUPPLY_TEMP_C, "ahu.recirc_sp": IDLE_RECIRC_FRACTION,
    "rooms.<room>.flow_sp_m3_s": IDLE_ROOM_FLOW_M3_S, "zones.<zone>.flow_sp_m3_s": IDLE_ROOM_FLOW_M3_S,
    "rooms.<room>.heater_duty_sp": 0.0, "rooms.<room>.fan_speed_sp_m_s": 0.0,
}


def _object_classes() -> dict[str, Any]:
    """Local bacpypes3 object classes (imported on use: declaring a run does not need bacpypes3)."""
    from bacpypes3.errors import PropertyError
    from bacpypes3.local.analog import AnalogInputObject, AnalogOutputObject, AnalogValueObjectCmd
    from bacpypes3.local.object import Object as LocalObject
    from bacpypes3.object import LargeAnalogValueObject

    class SensorObject(AnalogInputObject):  # type: ignore[misc]
        """An analog input: its present value is written only while out of service (BACnet 12.2.4)."""

        async def write_property(self, attr: Any, value: Any, index: Any = None, priority: Any = None) -> None:
            name = attr if isinstance(attr, str) else self._property_identifier_class(attr).attr
            if name == "presentValue" and not self.outOfService:
                raise PropertyError("writeAccessDenied")
            await super().write_property(attr, value, index, priority)

    class ClockObject(LocalObject, LargeAnalogValueObject):  # type: ignore[misc]
        """The virtual building's clock: writing it (a Unix time) starts the day at tick 0."""

        _on_write: Callable[[float], None] | None = None

        async def write_property(self, attr: Any, value: Any, index: Any = None, priority: Any = None) -> None:
            await super().write_property(attr, value, index, priority)
            name = attr if isinstance(attr, str) else self._property_identifier_class(attr).attr
            if name == "presentValue" and self._on_write is not None:
                self._on_write(float(self.presentValue))

    return {"analogInput": SensorObject, "analogValue": AnalogValueObjectCmd, "analogOutput": AnalogOutputObject,
            "clock": ClockObject}


@dataclass
class WorldInputs:
    """What acts on the building that no controller decides: per tick of the scenario."""

    t_out_c: np.ndarray                     # (n_ticks,) outdoor temperature [degC]
    occupied: np.ndarray                    # (n_ticks, n_rooms) actual occupancy [0/1]

    @classmethod
    def for_scenario(cls, sc: Scenario) -> "WorldInputs":
        """The same data the weather and occupancy services publish (their cores build it)."""
        from thermalsim.services.occupancy.core import OccupancyCore
        from thermalsim.services.weather.core import WeatherCore

        weather = WeatherCore.for_scenario(sc, "virtual-building")
        occ = OccupancyCore.for_scenario(sc, "virtual-building")
        rows = np.array([[occ.injector.actual_at(k)[r] for r in sc.rooms] for k in range(sc.n_ticks)], dtype=float)
        return cls(np.asarray(weather.actual_c[:sc.n_ticks], dtype=float), rows)


@dataclass
class BuildingModel:
    """The simulated physics behind the objects (pure: no BACnet here)."""

    sc: Scenario
    world: WorldInputs
    state: RoomState = field(init=False)
    tick: int = 0                           # the state on display is at t_tick
    energy_kwh: float = 0.0
    last: dict[str, float] = field(default_factory=dict)   # bus field -> value on display

    def __post_init__(self) -> None:
        self.reset()
        self.step(dict(RELINQUISH_DEFAULTS))   # warm the kernel (a first call is slow; tick 0 must not be late)
        self.reset()

    def reset(self) -> None:
        self.state = RoomState.uniform(len(self.sc.rooms), self.sc.initial_temp_c)
        self.tick, self.energy_kwh = 0, 0.0
        self.last = {}
        self._show_state()
        b = self.sc.building
        self.last.update({"ahu.supply_temp_c": RELINQUISH_DEFAULTS["ahu.supply_temp_sp_c"], "ahu.recirc_fraction": 0.8,
                          "ahu.power_kw": 0.0, "ahu.energy_kwh": 0.0, "ahu.heating_kw": 0.0, "ahu.cooling_kw": 0.0,
                          "ahu.fan_kw": 0.0, "ahu.spot_heater_kw": 0.0, "ahu.t_out_c": float(self.world.t_out_c[0]),
                          "ahu.t_mixed_c": self.sc.initial_temp_c, "ahu.t_coil_c": self.sc.initial_temp_c})
        for r in b.room_ids:
            self.last[f"rooms.{r}.flow_m3_s"] = 0.0

    def _show_state(self) -> None:
        seen = measure(self.state)
        for i, r in enumerate(self.sc.rooms):
            self.last[f"rooms.{r}.t_room_c"] = float(seen.t_room_c[i])
            self.last[f"rooms.{r}.t_desk_c"] = float(seen.t_desk_c[i])
        self.last["ahu.t_return_c"] = seen.t_return_c
        self.last["clock.sim_time_s"] = float(self.tick * TICK_S)

    @property
    def done(self) -> bool:
        return self.tick >= self.sc.n_ticks

    def step(self, commands: dict[str, float]) -> None:
        """Integrate tick ``self.tick`` with the commands present now (bus units, by field)."""
        sc, b, k = self.sc, self.sc.building, self.tick
        rooms = b.room_ids
        u = commands["ahu.supply_temp_sp_c"]
        r = commands.get("ahu.recirc_sp", RELINQUISH_DEFAULTS["ahu.recirc_sp"])
        if all(f"rooms.{x}.flow_sp_m3_s" in commands for x in rooms):
            flows = np.array([commands[f"rooms.{x}.flow_sp_m3_s"] for x in rooms])
        else:
            zone = np.array([commands.get(f"zones.{z.id}.flow_sp_m3_s", 0.0) for z in b.zones])
            flows = b.room_flows_from_zone_flows(zone)
        heater = np.array([commands.get(f"rooms.{x}.heater_duty_sp", 0.0) for x in rooms])
        heater = np.clip(heater, 0.0, 1.0)
        u, r, flows, _ = clip_command(b, u, r, np.maximum(flows, 0.0))
        t_out = float(self.world.t_out_c[k])
        res = plant_tick(self.state, PlantInputs(supply_temp_c=u, recirc_fraction=r, room_flow_m3_s=flows,
                                                 t_out_c=t_out, occupied=self.world.occupied[k], heater_duty=heater),
                         model=sc.plant_model, tau_s=TICK_S, room_params=b.stacked_params(), ahu_params=b.ahu_params)
        p = res.power
        self.energy_kwh += p.total_kw * TICK_S / 3600.0
        self.state = res.state
        self.tick = k + 1
        if sc.reset_daily and self.tick % TICKS_PER_DAY == 0 and not self.done:
            self.state = RoomState.uniform(len(rooms), sc.initial_temp_c)
        self._show_state()
        self.last.update({"ahu.supply_temp_c": u, "ahu.recirc_fraction": r, "ahu.power_kw": p.total_kw,
                          "ahu.energy_kwh": self.energy_kwh, "ahu.heating_kw": p.heating_kw,
                          "ahu.cooling_kw": p.cooling_kw, "ahu.fan_kw": p.fan_kw,
                          "ahu.spot_heater_kw": p.spot_heater_kw, "ahu.t_out_c": t_out, "ahu.t_mixed_c": p.t_mixed_c,
                          "ahu.t_coil_c": p.t_coil_c})
        for i, x in enumerate(rooms):
            self.last[f"rooms.{x}.flow_m3_s"] = float(flows[i])


class VirtualBuilding:
    """The BACnet device and the clock loop around a ``BuildingModel`` (see the module docstring)."""

    def __init__(self, sc: Scenario, pm: PointMap, *, speed: float, port: int, host: str = "127.0.0.1",
                 world: WorldInputs | None = None):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        if not pm.has("clock.sim_epoch_s"):
            from thermalsim.building import ConfigError

            raise ConfigError(pm.path, "points", "a virtual building needs clock.sim_epoch_s (a largeAnalogValue): "
                                                 "it starts its day when the adapter writes it")
        self.sc, self.pm, self.speed, self.port, self.host = sc, pm, speed, port, host
        self.tick_wall_s = TICK_S / speed
        self.model = BuildingModel(sc, world or WorldInputs.for_scenario(sc))
        self.epoch: float | None = None
        self.late_steps = 0
        self.max_late_s = 0.0
        self.objects: dict[str, Any] = {}
        self.app: Any = None
        self._wake = asyncio.Event()

    # -- objects ------------------------------------------------------------------------------
    def _make_objects(self) -> list[Any]:
        from bacpypes3.basetypes import EngineeringUnits, StatusFlags

        classes = _object_classes()
        out = []
        for p in self.pm.points:
            common = dict(objectIdentifier=(p.object_type, p.instance), objectName=p.field,
                          description=p.spec.description[:64], statusFlags=StatusFlags([0, 0, 0, 0]),
                          units=EngineeringUnits(p.unit), outOfService=False)
            if p.template == "clock.sim_epoch_s":
                obj = classes["clock"](**common, presentValue=0.0)
                obj._on_write = self._on_epoch
            elif p.direction == "write":
                default = RELINQUISH_DEFAULTS.get(p.template, 0.0)
                raw = float(p.from_bus(default))
                obj = classes[p.object_type](**common, presentValue=raw, relinquishDefault=raw)
            else:
                obj = classes["analogInput"](**common, presentValue=float(p.from_bus(self.model.last.get(p.field, 0.0))),
                                             covIncrement=0.01)
            self.objects[p.field] = obj
            out.append(obj)
        return out

    def _on_epoch(self, epoch: float) -> None:
        log.info("clock written: tick 0 at Unix time %.3f (%.3f s from now); the day starts", epoch,
                 epoch - time.time())
        self.epoch = epoch
        self.model.reset()
        self.late_steps, self.max_late_s = 0, 0.0
        self._publish()
        self._wake.set()

    def _commands(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for p in self.pm.writes:
            raw = self.objects[p.field].presentValue
            try:
                out[p.field] = p.to_bus(float(raw))
            except (TypeError, ValueError):
                out[p.field] = RELINQUISH_DEFAULTS.get(p.template, 0.0)
        return out

    def _publish(self) -> None:
        """Show the model's values on the read objects (skipping any object out of service)."""
        for p in self.pm.reads:
            obj = self.objects[p.field]
            if obj.outOfService:
                continue
            value = self.model.last.get(p.field)
            if value is not None and math.isfinite(value):
                obj.presentValue = float(p.from_bus(value))

    # -- the clock loop --------------------------------------------------------------------------
    async def _clock(self) -> None:
        last_hour = -1
        while True:
            if self.epoch is None or self.model.done:
                self._wake.clear()
                await self._wake.wait()
                continue
            epoch = self.epoch
            due = epoch + (self.model.tick + 1) * self.tick_wall_s
            delay = due - time.time()
            if delay > 0:
                try:
                    await asyncio.wait_for(self._wake.wait(), delay)
                    self._wake.clear()
                    continue              # the clock was rewritten: start over
                except asyncio.TimeoutError:
                    pass
            if self.epoch != epoch:
                continue
            late = time.time() - due
            if late > self.tick_wall_s:
                self.late_steps += 1
                self.max_late_s = max(self.max_late_s, late)
                if self.late_steps <= 5 or self.late_steps % 100 == 0:
                    log.warning("tick %d integrated %.3f s late (more than one tick; %d late so far)",
                                self.model.tick, late, self.late_steps)
            self.model.step(self._commands())
            self._publish()
            hour = self.model.tick * TICK_S // 3600
            if hour != last_hour and self.model.tick % 120 == 0:
                last_hour = hour
                m = self.model.last
                log.info("sim %02d:00  room air %.2f degC  power %.2f kW  energy %.2f kWh", hour % 24,
                         m.get(f"rooms.{self.sc.rooms[0]}.t_room_c", math.nan), m["ahu.power_kw"], m["ahu.energy_kwh"])
            if self.model.done:
                log.info("the scenario's %d ticks are done (energy %.3f kWh; %d late steps, max %.3f s); holding",
                         self.sc.n_ticks, self.model.energy_kwh, self.late_steps, self.max_late_s)

    async def serve(self, ready: Callable[[], None] | None = None) -> None:
        from bacpypes3.app import Application

        inst = self.pm.device.instance if self.pm.device.instance is not None else 599
        self.app = Application.from_args(bacnet_args(f"{self.host}/8:{self.port}", inst, "thermalsim-virtual-building"))
        for obj in self._make_objects():
            self.app.add_object(obj)
        clock = self.pm.get("clock.sim_epoch_s")
        log.info("virtual BACnet building on %s:%d (device %d): %d objects, %g x real time; waiting for the clock "
                 "write (%s)", self.host, self.port, inst, len(self.objects), self.speed,
                 clock.name if clock is not None else "no clock point: it will never start")
        if ready:
            ready()
        try:
            await self._clock()
        finally:
            self.app.close()


def run_virtual_building(sc: Scenario, pm: PointMap, *, speed: float, port: int, host: str = "127.0.0.1") -> int:
    """Serve until SIGINT/SIGTERM (the CLI's ``virtual-building``); returns an exit code."""
    import signal

    vb = VirtualBuilding(sc, pm, speed=speed, port=port, host=host)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        task = asyncio.create_task(vb.serve(lambda: print(f"virtual-building ready on {host}:{port}", flush=True)))
        waiter = asyncio.create_task(stop.wait())
        await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
        task.cancel()
        try:
            await task
        except asyncio.CancelledError:
            pass
        if task.done() and not task.cancelled() and task.exception():
            raise task.exception()  # type: ignore[misc]

    asyncio.run(main())
    log.info("virtual building stopped at tick %d (%d late steps)", vb.model.tick, vb.late_steps)
    return 0


def point_for(pm: PointMap, field_name: str) -> Point:
    p = pm.get(field_name)
    if p is None:
        raise KeyError(f"{pm.path}: no point for {field_name}")
    return p
