"""BMS adapter core: a building over BACnet/IP in the plant's place (docs/bms.md).

It declares the plant's inputs and outputs (``plant_inputs`` / ``plant_outputs`` of
services/plant/core.py, without ``plant/state``: a building has no model state to report),
so the controller, the SPOT agents, the logger and the analyser run unchanged. The VOLTTRON
driver pattern: get point (``read``), set point (``write``), revert point / revert all
(``relinquish``: Null at the adapter's priority).

Tick k on the wall clock (the run is paced: tick k spans [A + k T, A + (k+1) T) with A the
wall time of tick 0 and T = 30 s / speed):

1. ``release(k)``: the readings taken at the start of tick k (at k = 0 read now, after
   writing the virtual building's clock if the map has one) are judged (missing, NaN, out of
   range, flagged by the device, stuck: ``thermalsim.bms.safety.ReadingGuard``) and published
   as ``plant/rooms`` - room air, desk (or, without desk sensors, room air plus the
   occupied-region offset of the estimator, ``thermalsim.control.estimator``) and return air.
2. ``step(k)``: the controller's command (decision ticks) and the SPOT commands are clamped
   into each point's bounds and rate limit and written at the point's priority; the adapter
   then waits for the end of the tick, reads everything once (ReadPropertyMultiple; with the
   virtual building's ``clock.sim_time_s`` it waits for the building to show t_(k+1)) and
   publishes ``plant/ahu``: what the equipment did over tick k, its power, and every clamp
   (``clipped``). Those readings are the ones ``release(k + 1)`` judges.

Safety: at start-up every command point is relinquished (a crashed run may have left values
at the adapter's priority; they are reported); a watchdog thread relinquishes every point when
no controller command arrives for ``watchdog.periods`` decision periods of wall time, and
nothing (not even a SPOT set point) is written again until a controller command arrives; on stop,
abort or a fatal reading fault every point is relinquished, handing the building back to its
own control. Faults are ErrorReports naming the point (``svc/<name>/error``).
"""
from __future__ import annotations

import logging
import math
import os
import threading
import time
from typing import Any

import numpy as np

from thermalsim.bms.bacnet import BacnetLink, DeviceUnreachable
from thermalsim.bms.pointmap import Point, PointMap, device_problems, load_point_map
from thermalsim.bms.safety import Reading, ReadingGuard, Watchdog, clamp_write
from thermalsim.building import ConfigError
from thermalsim.control.estimator import DeltaObserver
from thermalsim.protocols import AhuState, Diagnostics, ErrorReport, RoomStates
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore, TickInputs
from thermalsim.runtime.declare import ServiceSpec, service_spec
from thermalsim.scenario import TICK_S, Scenario
from thermalsim.services.plant.core import command_due, plant_inputs, plant_outputs

log = logging.getLogger(__name__)

#: overrides the point map's device address (the one-command demo's virtual building port)
ADDRESS_ENV = "THERMALSIM_BMS_ADDRESS"
#: diagnostics (wall-clock figures) every this many ticks
DIAG_EVERY_TICKS = 20
#: how long (tick periods past a tick's start) the adapter waits for a building clock to show it
CLOCK_WAIT_TICKS = 3.0


class BmsFault(RuntimeError):
    """A fault the adapter cannot bridge (the message names the point): the run stops and every
    point is relinquished."""


def load_scenario_point_map(sc: Scenario) -> PointMap:
    if sc.bms_point_map is None:
        raise ConfigError(sc.path, "bms.point_map", "the BMS adapter needs a point map ([bms] point_map)")
    return load_point_map(sc.bms_point_map, sc.building, address_override=os.environ.get(ADDRESS_ENV) or None)


def open_checked_link(pm: PointMap) -> BacnetLink:
    """Connect, check the device answers and that the map agrees with it (before any write):
    DeviceUnreachable if it does not answer, ConfigError for the first mismatch (all logged)."""
    link = BacnetLink(pm.device)
    try:
        name = link.check_device()
        log.info("BACnet device %s answers: %r", pm.device.address, name)
        problems = device_problems(pm, link.probe(pm))
        for prob in problems:
            log.error("%s", prob)
        if problems:
            raise problems[0]
    except BaseException:
        link.close()
        raise
    return link


class BmsCore(ServiceCore):
    """The BMS adapter (see the module docstring)."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        sc = ctx.scenario
        if sc.bms_point_map is None:
            raise ConfigError(sc.path, "bms.point_map", "the services table has a BMS adapter but the scenario names "
                                                        "no point map ([bms] point_map)")
        if not sc.paced:
            raise ConfigError(sc.path, "pacing.mode", 'a BMS adapter needs [pacing] mode = "wall-clock"')
        return service_spec(ctx.name, "plant", inputs=plant_inputs(ctx), outputs=plant_outputs(), long_steps=True,
                            description="BMS adapter: the building's points over BACnet/IP")

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        super().__init__(ctx, spec)
        sc = ctx.scenario
        self.sc = sc
        self.rooms = sc.rooms
        self.pm = load_scenario_point_map(sc)
        self.tick_wall_s = TICK_S / sc.pacing_speed
        self.spot_topics = tuple(f"spot/{r}/command" for r in self.rooms) if sc.spot_enabled else ()
        self.guards = {p.field: ReadingGuard(p, self.pm.max_hold_ticks) for p in self.pm.reads
                       if p.template != "clock.sim_time_s"}
        self.estimator = None if self.pm.has_desk_temperatures else DeltaObserver(
            sc.building.stacked_params(), sc.plant_model, float(TICK_S), len(self.rooms))
        self.written: dict[str, float] = {}            # field -> last value written [bus unit]
        self.baseline: dict[str, float] = {}           # field -> the equipment's value before our first write
        self.ahu_targets: dict[str, float] = {}        # the last controller command, by field [bus unit]
        self.written_tick: dict[str, int] = {}
        self.relinquished = True                       # nothing of ours is in the priority arrays
        self.events: list[tuple[str, str]] = []        # (topic, reason) waiting to be published
        self.lock = threading.Lock()
        # held around every write to the device and around the watchdog's fire and relinquish:
        # a write computed before the watchdog fired never lands after its relinquish
        self.io_lock = threading.Lock()
        self.anchor: float | None = None
        self.readings: dict[str, Reading] = {}
        self.judged: dict[str, float] = {}
        self.energy_prev: float | None = None
        self.late_writes = 0
        self.behind_reads = 0
        self.io_wall_s = 0.0
        self.watchdog = Watchdog(self.pm.watchdog_periods * sc.decision_period_ticks * self.tick_wall_s)
        self.link = open_checked_link(self.pm)
        try:
            self._relinquish_leftovers()
        except BaseException:
            self.link.close()
            raise
        self._stop = threading.Event()
        self._watch = threading.Thread(target=self._watchdog_loop, name="bms-watchdog", daemon=True)
        self._watch.start()

    # -- relinquish ------------------------------------------------------------------------------
    def _relinquish_leftovers(self) -> None:
        slots = self.link.priority_slots(self.pm.writes)
        for field_name, value in slots.items():
            if value is not None:
                p = self.pm.get(field_name)
                assert p is not None
                self._event(f"bms/{field_name}", f"{p.name}: {value:.6g} was left at priority {p.priority} "
                                                 "(a run that did not stop cleanly?); relinquished before the start")
        self.relinquish_all("start-up")
        # what the equipment does without us: where a rate-limited point's first move starts from
        found = self.link.read(self.pm.writes)
        self.baseline = {f: r.value for f, r in found.items() if r.value is not None and math.isfinite(r.value)}

    def relinquish_all(self, why: str) -> list[str]:
        """Write Null at our priority on every command point (BACnet relinquish); returns refusals."""
        try:
            errors = self.link.relinquish(self.pm.writes)
        except DeviceUnreachable as exc:
            errors = [str(exc)]
        with self.lock:
            self.relinquished = True
            self.written.clear()
            self.written_tick.clear()
        if errors:
            log.error("relinquish (%s): %d refusal(s): %s", why, len(errors), "; ".join(errors))
        else:
            log.info("relinquished %d command points at their priority (%s)", len(self.pm.writes), why)
        return errors

    def _watchdog_loop(self) -> None:
        period = min(0.05, self.tick_wall_s / 2)
        while not self._stop.wait(period):
            with self.io_lock:
                if not self.watchdog.due(time.monotonic()):
                    continue
                msg = (f"no controller command for {self.watchdog.timeout_s:.2f} s of wall time "
                       f"({self.pm.watchdog_periods} decision periods): every point relinquished until the "
                       "controller commands again")
                log.error("watchdog: %s", msg)
                self.relinquish_all("watchdog")
            self._event("bms/watchdog", msg)

    def _event(self, topic: str, reason: str) -> None:
        with self.lock:
            self.events.append((topic, reason))

    def _drain_events(self, tick: int) -> list[Outbound]:
        with self.lock:
            evs, self.events = self.events, []
        return [(f"svc/{self.name}/error", ErrorReport(**self.header(tick), topic=t, reason=r[:1000])) for t, r in evs]

    # -- readings --------------------------------------------------------------------------------
    def _read(self, points: list[Point] | None = None) -> dict[str, Reading]:
        t0 = time.perf_counter()
        pts = self.pm.reads if points is None else points
        try:
            got = self.link.read(pts)
        except DeviceUnreachable as exc:
            got = {p.field: Reading(None, error=str(exc)) for p in pts}
        self.io_wall_s += time.perf_counter() - t0
        return got

    def _read_fresh(self, tick: int) -> dict[str, Reading]:
        """Read at the start of ``tick``; with a building clock, wait (up to ``CLOCK_WAIT_TICKS``
        tick periods past the tick's start) until it shows that tick's state - a virtual building
        on a loaded machine may step late - and report a building that is ahead (the run fell
        behind) or still behind when the wait ends (stale readings used). The wait polls the
        clock alone (one small request), so a late building is not slowed further by full reads."""
        expected = tick * TICK_S
        clock = self.pm.get("clock.sim_time_s")
        if clock is None:
            return self._read()
        assert self.anchor is not None
        give_up = self.anchor + (tick + CLOCK_WAIT_TICKS) * self.tick_wall_s
        while True:
            shown = self._read([clock]).get(clock.field, Reading(None)).value
            if shown is not None and shown >= expected - 0.5 or time.time() > give_up:
                break
            time.sleep(min(0.002, self.tick_wall_s / 20))
        got = self._read()
        shown = got.get(clock.field, Reading(None)).value
        log.debug("tick %d: building clock shows %s s (expected %d) at %.4f s after tick 0", tick, shown,
                  expected, time.time() - self.anchor)
        if shown is None or shown < expected - 0.5:
            self._event("bms/clock", f"the building still shows t = {shown} s at tick {tick} "
                                     f"(expected {expected} s) {CLOCK_WAIT_TICKS} tick periods late: stale "
                                     "readings used")
        elif shown > expected + 0.5:
            self.behind_reads += 1
            self._event("bms/clock", f"the building shows t = {shown:.0f} s at tick {tick} (t = {expected} s): "
                                     f"the run is {(shown - expected) / TICK_S:.0f} tick(s) behind it")
        return got

    def _judge(self, readings: dict[str, Reading], tick: int, stamp: int | None = None
               ) -> tuple[dict[str, float], list[Outbound]]:
        """Readings of the start of ``tick``, judged; fault reports stamped ``stamp`` (the tick being
        stepped: the reports of step(k) go out with tick k)."""
        values: dict[str, float] = {}
        faults: list[str] = []
        fatal: list[str] = []
        for field_name, guard in self.guards.items():
            verdict = guard.check(readings.get(field_name, Reading(None, error="not read")), tick * TICK_S)
            if verdict.fault:
                (fatal if verdict.fatal else faults).append(verdict.fault)
            if verdict.value is not None:
                values[field_name] = verdict.value
        if fatal:
            self.relinquish_all("fatal reading fault")
            raise BmsFault(f"tick {tick}: " + "; ".join(fatal) + " - every point relinquished, the building is back "
                                                                 "under its own control")
        for f in faults:
            log.warning("tick %d: %s", tick, f)
        k = tick if stamp is None else stamp
        return values, [(f"svc/{self.name}/error", ErrorReport(**self.header(k), topic=f"bms/{f.split(' ', 1)[0]}",
                                                               reason=f[:1000])) for f in faults]

    # -- the tick --------------------------------------------------------------------------------
    def release(self, tick: int) -> list[Outbound]:
        out: list[Outbound] = []
        if tick == 0:
            self.readings = self._read()        # the building as found (a virtual one holds its initial state)
            self.judged, out = self._judge(self.readings, 0)
            self.energy_prev = self.judged.get("ahu.energy_kwh")
        v = self.judged
        t_un = np.array([v[f"rooms.{r}.t_room_c"] for r in self.rooms])
        if self.estimator is None:
            t_oc = np.array([v[f"rooms.{r}.t_desk_c"] for r in self.rooms])
        else:
            _, delta = self.estimator.state(t_un)
            t_oc = t_un + delta
        t_ret = v.get("ahu.t_return_c", float(np.mean(t_un)))
        rooms = RoomStates(**self.header(tick), room_ids=self.rooms, t_oc_c=tuple(float(x) for x in t_oc),
                           t_un_c=tuple(float(x) for x in t_un), t_return_c=float(t_ret))
        return self._drain_events(tick) + out + [("plant/rooms", rooms)]

    def _targets(self, tick: int, inputs: TickInputs) -> dict[str, float]:
        """What the controller wants now: its last command (kept between decisions, so a
        rate-limited point keeps ramping towards it) and this tick's SPOT commands."""
        targets: dict[str, float] = {}
        if command_due(self.sc, tick):
            cmd = inputs.get("control/ahu", lag=self.sc.command_delay_ticks)
            if cmd.room_ids != self.rooms:
                raise ValueError(f"control/ahu room_ids {cmd.room_ids} do not match the building {self.rooms}")
            with self.io_lock:
                resumed = self.watchdog.command(time.monotonic())
            if resumed:
                self._event("bms/watchdog", "controller commands again: taking the points back")
            targets["ahu.supply_temp_sp_c"] = cmd.supply_temp_c
            targets["ahu.recirc_sp"] = cmd.recirc_fraction
            flows = dict(zip(self.rooms, cmd.room_flow_m3_s))
            if self.pm.flow_per_room:
                targets.update({f"rooms.{r}.flow_sp_m3_s": flows[r] for r in self.rooms})
            else:
                targets.update({f"zones.{z.id}.flow_sp_m3_s": float(sum(flows[r] for r in z.room_ids))
                                for z in self.sc.building.zones})
            self.ahu_targets = dict(targets)
        elif not self.relinquished:
            targets.update(self.ahu_targets)
        for topic in self.spot_topics:
            s = inputs.get(topic)
            targets[f"rooms.{s.room_id}.heater_duty_sp"] = s.heater_duty
            targets[f"rooms.{s.room_id}.fan_speed_sp_m_s"] = s.fan_speed_m_s
        return {f: x for f, x in targets.items() if self.pm.has(f)}

    def _write(self, tick: int, targets: dict[str, float]) -> tuple[list[str], list[str], int]:
        """Clamp and write; returns (clamp notes, write refusals, number of points written)."""
        notes: list[str] = []
        writes: dict[Point, float] = {}
        with self.lock:
            refresh = self.relinquished
            for field_name, target in targets.items():
                p = self.pm.get(field_name)
                assert p is not None
                prev = self.written.get(field_name)
                if prev is not None:
                    c = clamp_write(p, float(target), prev, (tick - self.written_tick[field_name]) * TICK_S)
                else:                        # the first move, from what the equipment does now (one tick)
                    c = clamp_write(p, float(target), self.baseline.get(field_name), float(TICK_S))
                notes += c.notes
                if refresh or prev is None or c.value != prev:
                    writes[p] = c.value
        t0 = time.perf_counter()
        with self.io_lock:
            if self.watchdog.fired:
                # relinquished by the watchdog: nothing is written - the SPOT set points neither -
                # until a controller command takes the points back (docs/bms.md, safety)
                return notes, [], 0
            try:
                refused = self.link.write(writes)
            except DeviceUnreachable as exc:
                refused = {p.field: str(exc) for p in writes}
        self.io_wall_s += time.perf_counter() - t0
        if self.anchor is not None and log.isEnabledFor(logging.DEBUG):
            log.debug("tick %d: wrote %d point(s) by %.4f s after tick 0: %s", tick, len(writes),
                      time.time() - self.anchor, {p.field: round(v, 4) for p, v in writes.items()})
        with self.lock:
            for p, value in writes.items():
                if p.field not in refused:
                    self.written[p.field] = value
                    self.written_tick[p.field] = tick
            if writes and not refused:
                self.relinquished = False
        return notes, list(refused.values()), len(writes)

    def _start_clock(self) -> None:
        """Tick 0 starts now, with the first command in hand (a controller's first decision may take
        seconds: start-up, not lateness). A virtual building's clock is written to the same instant."""
        self.anchor = time.time()
        epoch = self.pm.get("clock.sim_epoch_s")
        if epoch is not None:
            for err in self.link.write_double(epoch, self.anchor):
                raise BmsFault(f"cannot start the virtual building's clock: {err}")

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        if tick == 0:
            self._start_clock()
        assert self.anchor is not None
        occ = np.asarray(inputs.get("occupancy/actual").occupied, dtype=float)
        t_out = float(inputs.get("weather/actual").t_out_c)
        heater = np.array([inputs.get(t).heater_duty for t in self.spot_topics]) if self.spot_topics else \
            np.zeros(len(self.rooms))
        notes, refused, n_written = self._write(tick, self._targets(tick, inputs))
        out: list[Outbound] = []
        for err in refused:
            log.error("tick %d: %s", tick, err)
            out.append((f"svc/{self.name}/error", ErrorReport(**self.header(tick), topic="bms/write", reason=err[:1000])))
        end = self.anchor + (tick + 1) * self.tick_wall_s
        self._check_write_in_time(tick, n_written, time.time() - end)
        if self.estimator is not None:
            self.estimator.advance(occ, heater)
        delay = end - time.time()
        if delay > 0:
            time.sleep(delay)
        self.readings = self._read_fresh(tick + 1)
        self.judged, faults = self._judge(self.readings, tick + 1, stamp=tick)
        out += faults
        out.append(("plant/ahu", self._ahu_state(tick, t_out, heater, notes)))
        if tick % DIAG_EVERY_TICKS == DIAG_EVERY_TICKS - 1:
            out.insert(0, (f"diag/{self.name}", Diagnostics(
                **self.header(tick), wall_ms=self.io_wall_s * 1e3, cpu_ms=time.process_time() * 1e3,
                detail=f"BACnet I/O wall time so far; writes finished after their tick: {self.late_writes}; "
                       f"building ahead of the run: {self.behind_reads}")))
        return self._drain_events(tick) + out

    def _check_write_in_time(self, tick: int, n_written: int, past_end_s: float) -> None:
        """A write acknowledged after the end of its tick on the wall clock [s past it] may have
        missed the building's step of that tick (a free-running building integrates tick k at
        the tick's end): the commands then act from tick k + 1. Reported per tick
        (``bms/late-write``, counted in the KPI ``bms_late_writes_n``), so a divergence from the
        simulated twin can be traced to the ticks it comes from (conservative: a write the
        device applied just in time but acknowledged late is counted too)."""
        if n_written == 0 or past_end_s <= 0.0:
            return
        self.late_writes += 1
        self._event("bms/late-write", f"tick {tick}: {n_written} set point(s) written {past_end_s:.3f} s after the "
                                      "tick's end on the wall clock: they may act from tick "
                                      f"{tick + 1} (late writes so far: {self.late_writes})")

    def _ahu_state(self, tick: int, t_out: float, heater: np.ndarray, notes: list[str]) -> AhuState:
        from thermalsim.services.controller.core import project_onto_schema

        v, w = self.judged, self.written
        u = v.get("ahu.supply_temp_c", w.get("ahu.supply_temp_sp_c", math.nan))
        r = v.get("ahu.recirc_fraction", w.get("ahu.recirc_sp", self.sc.building.ahu.recirc_max))
        if all(f"rooms.{x}.flow_m3_s" in v for x in self.rooms):
            flows = np.array([v[f"rooms.{x}.flow_m3_s"] for x in self.rooms])
        elif self.pm.flow_per_room:
            flows = np.array([w.get(f"rooms.{x}.flow_sp_m3_s", 0.0) for x in self.rooms])
        else:
            zone = np.array([w.get(f"zones.{z.id}.flow_sp_m3_s", 0.0) for z in self.sc.building.zones])
            flows = self.sc.building.room_flows_from_zone_flows(zone)
        t_ret = v.get("ahu.t_return_c", float(np.mean([v[f"rooms.{x}.t_room_c"] for x in self.rooms])))
        t_mx = v.get("ahu.t_mixed_c", r * t_ret + (1.0 - r) * t_out)
        if "ahu.power_kw" in v:
            power = v["ahu.power_kw"]
        else:
            energy = v.get("ahu.energy_kwh")
            power = 0.0 if energy is None or self.energy_prev is None else \
                max(energy - self.energy_prev, 0.0) * 3600.0 / TICK_S
        self.energy_prev = v.get("ahu.energy_kwh", self.energy_prev)
        values, moved = project_onto_schema(AhuState, dict(
            supply_temp_c=float(u if math.isfinite(u) else 0.0), recirc_fraction=float(r),
            room_flow_m3_s=tuple(float(x) for x in flows), total_flow_m3_s=float(np.sum(flows)), t_out_c=t_out,
            t_mixed_c=float(t_mx), t_coil_c=float(v.get("ahu.t_coil_c", min(u, t_mx))),
            heating_kw=float(v.get("ahu.heating_kw", 0.0)), cooling_kw=float(v.get("ahu.cooling_kw", 0.0)),
            fan_kw=float(v.get("ahu.fan_kw", 0.0)), spot_heater_kw=float(v.get("ahu.spot_heater_kw", 0.0)),
            power_kw=float(power)))
        clipped = "; ".join(notes + [f"reported {m}" for m in moved])
        return AhuState(**self.header(tick), clipped=clipped[:1000], **values)

    def finish(self, status: str, reason: str = "") -> None:
        self._stop.set()
        self._watch.join(timeout=2.0)
        try:
            self.relinquish_all(f"run {status}")
        finally:
            log.info("BMS adapter done (%s): %d writes finished after their tick, building ahead %d times, "
                     "BACnet I/O %.2f s wall", status, self.late_writes, self.behind_reads, self.io_wall_s)
            self.link.close()
