"""Coordinator: the run's clock. It starts the run when every service is present, bounds how
far anyone runs ahead, watches progress, and stops (or aborts) the run.

No barrier: determinism comes from the dataflow (every service steps tick k once the inputs
its declaration requires are in), so the coordinator only grants a window - every tick below
``until_tick`` may be computed - and moves it on as the slowest service reports progress
(``svc/<name>/progress`` every few ticks). The slowest service is the recorder, downstream of
everyone, so a recorded tick is a completed one. The run stops once every service has
completed the last tick. If the slowest service makes no progress for ``stall_timeout_s``,
the run is aborted and the coordinator names the service the others are waiting on (derived
from the declarations: who owns the topic each blocked service is missing). A service whose
liveliness token disappears (crash, ``kill -9``: reported by Zenoh within about 0.5 s) aborts
the run at once, naming the service; every service then stops and the recorder finishes its
MCAP as 'aborted'.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from tqdm import tqdm

from thermalsim.protocols import Grant, Progress, ProtocolError, RunControl, ServiceReady, Topics, decode, encode
from thermalsim.protocols.messages import PacingReport
from thermalsim.protocols.messages import PROTOCOL_VERSION, ErrorReport
from thermalsim.runtime.bus import ZenohBus
from thermalsim.runtime.declare import COORDINATOR
from thermalsim.runtime.plan import Plan
from thermalsim.scenario import TICK_S, Scenario
from thermalsim.services.coordinator.pacing import WallClockPacer

log = logging.getLogger("thermalsim.coordinator")

#: how far (ticks) any service may run ahead of the slowest one
WINDOW_TICKS = 60


class RunAborted(RuntimeError):
    pass


@dataclass
class CoordinatorResult:
    status: str
    reason: str
    ticks_done: int
    wall_s: float
    loop_s: float = 0.0          # from the start of tick 0 to the last tick completed
    startup_s: float = 0.0       # from the router's start to every service ready
    late_ticks: int = 0          # wall-clock pacing: ticks completed more than a tick after their end
    max_late_s: float = 0.0


class Coordinator:
    def __init__(self, sc: Scenario, run_id: str, bus: ZenohBus, plan: Plan, *, ready_timeout_s: float = 90.0,
                 stall_timeout_s: float = 600.0, progress: bool = True, window_ticks: int = WINDOW_TICKS):
        self.sc = sc
        self.topics = Topics(run_id)
        self.bus = bus
        self.plan = plan
        self.planned = list(plan.names)
        self.ready_timeout_s = ready_timeout_s
        self.stall_timeout_s = stall_timeout_s
        self.progress = progress
        self.window_ticks = window_ticks
        self.alive: set[str] = set()
        self.done_through: dict[str, int] = {n: -1 for n in self.planned}
        self.waiting: dict[str, tuple[str, ...]] = {}
        self.granted = 0
        #: wall-clock pacing (services/coordinator/pacing.py); None: logical time
        self.pacer = WallClockPacer(sc.pacing_speed, TICK_S) if sc.paced else None
        #: the service in the plant's place: the wall time it completes tick 0 is pacing's origin
        self.pace_origin_service = plan.graph.owner_of("plant/rooms") if self.pacer is not None else None
        self.pace_origin_s: float | None = None
        #: a plant's place without model state (no plant/state) is a building - the BMS adapter - which
        #: paces itself on the building's clock: the coordinator then measures lateness, never holds it back
        self.building_paces = self.pace_origin_service is not None and plan.graph.owner_of("plant/state") is None

    def _publish(self, suffix: str, msg: object) -> None:
        self.bus.publish(self.topics.key(suffix), encode(msg))

    def _control(self, tick: int, kind: str, reason: str) -> None:
        self._publish("clock/control", RunControl(run_id=self.topics.run_id, tick=tick, sim_time_s=tick * TICK_S,
                                                  source=COORDINATOR, kind=kind, reason=reason))

    def _grant(self, until: int) -> None:
        self.granted = until
        k = max(min(self.done_through.values()), 0)
        self._publish("clock/grant", Grant(run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S,
                                           source=COORDINATOR, until_tick=until, n_ticks=self.sc.n_ticks))

    def _pacing_report(self, done_through: int, final: bool) -> None:
        pacer = self.pacer
        assert pacer is not None
        k = min(max(done_through, 0), self.sc.n_ticks - 1)
        self._publish("clock/pacing", PacingReport(
            run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=COORDINATOR, speed=pacer.speed,
            ticks_done=done_through + 1, late_ticks=pacer.late_ticks, max_late_s=round(pacer.max_late_s, 6),
            behind_s=round(pacer.behind_s(done_through, time.monotonic()), 6), final=final))

    def _note_pace_origin(self, source: str, tick: int) -> None:
        """Pacing's origin: the wall time the plant's place reports tick 0 complete. A building
        (the BMS adapter) starts its clock at tick 0, so grants must follow the same instant: a
        later origin (the slowest service's tick 0, e.g. a controller's first decision when
        commands act ``command_delay_ticks`` late) would hold the adapter behind the building for
        the whole run (docs/bms.md section 4)."""
        pacer = self.pacer
        if pacer is None or source != self.pace_origin_service or tick < 0:
            return
        now = time.monotonic()
        if not self.building_paces:
            if self.pace_origin_s is None:
                self.pace_origin_s = now
            return
        # A building's tick k ends no earlier than (its clock's start + one tick) + k periods, so
        # now - k periods bounds the origin from above; the least bound is the origin plus the least
        # report delay - robust to a coordinator starved of CPU when tick 0's report arrived.
        estimate = now - tick * pacer.period_s
        if self.pace_origin_s is None or estimate < self.pace_origin_s:
            self.pace_origin_s = estimate
            if pacer.started:
                pacer.reanchor(estimate)

    def _pace(self, low: int, now: float) -> None:
        """Judge newly completed ticks against the wall clock; log the late ones; report hourly."""
        pacer = self.pacer
        if pacer is None:
            return
        if not pacer.started:
            origin = now if self.pace_origin_s is None else min(self.pace_origin_s, now)
            pacer.start(origin)
            log.info("tick 0 complete (%s at %.3f s before the last service): pacing on the wall clock at %g x real "
                     "time (a tick every %.3f s)", self.pace_origin_service or "every service", now - origin,
                     pacer.speed, pacer.period_s)
        before = pacer.checked_through
        for k, past in pacer.observe(low, now):
            if pacer.late_ticks <= 5 or pacer.late_ticks % 100 == 0:
                log.warning("tick %d completed %.3f s after its end on the wall clock (late ticks so far: %d)",
                            k, past, pacer.late_ticks)
        hour = 3600 // TICK_S
        if low // hour != before // hour and low < self.sc.n_ticks - 1:
            self._pacing_report(low, final=False)

    def _events(self, timeout_s: float) -> ServiceReady | None:
        ev = self.bus.recv(timeout_s)
        if ev is None:
            return None
        if ev.kind in ("alive", "dead"):
            name = ev.key.rsplit("/", 1)[1]
            if ev.kind == "alive":
                self.alive.add(name)
            else:
                self.alive.discard(name)
                if name in self.planned:
                    raise RunAborted(f"service '{name}' died (its liveliness token disappeared)")
            return None
        suffix = self.topics.suffix(ev.key)
        parts = suffix.split("/")
        if len(parts) != 3 or parts[0] != "svc" or self.plan.graph.owner_of(suffix) != parts[1]:
            log.warning("coordinator ignored a message on %s (no service of this run owns it)", suffix)
            return None
        try:
            if parts[2] == "ready":
                return decode(ev.payload, ServiceReady)
            if parts[2] == "progress":
                msg = decode(ev.payload, Progress)
                if msg.source == parts[1]:
                    self.done_through[msg.source] = max(self.done_through[msg.source], msg.tick)
                    self._note_pace_origin(msg.source, msg.tick)
                    if msg.waiting_for:
                        self.waiting[msg.source] = tuple(t.split("@", 1)[0] for t in msg.waiting_for.split(","))
                        log.info("%s blocked %.1f s at tick %d waiting for %s", msg.source, msg.blocked_s,
                                 msg.tick + 1, msg.waiting_for)
                    else:
                        self.waiting.pop(msg.source, None)
            elif parts[2] == "error":
                rep = decode(ev.payload, ErrorReport)
                log.warning("service %s reports (%s, tick %d): %s", rep.source, rep.topic, rep.tick,
                            rep.reason)
        except ProtocolError as exc:
            log.warning("coordinator rejected a message on %s: %s", suffix, exc)
        return None

    def _until(self, low: int) -> int:
        """The grant: the window past the slowest service, and (paced) no tick before it is due."""
        until = min(low + 1 + self.window_ticks, self.sc.n_ticks)
        if self.pacer is not None and not self.building_paces:
            until = min(until, self.pacer.grantable(time.monotonic()))
        return until

    def wait_ready(self) -> None:
        ready: set[str] = set()
        digest = self.plan.graph.digest()
        deadline = time.monotonic() + self.ready_timeout_s
        while ready != set(self.planned):
            if time.monotonic() > deadline:
                raise RunAborted(f"services not ready after {self.ready_timeout_s:.0f} s: "
                                 f"{sorted(set(self.planned) - ready)}")
            msg = self._events(0.2)
            if msg is None:
                continue
            if msg.protocol_version != PROTOCOL_VERSION:
                raise RunAborted(f"service '{msg.source}' speaks protocol {msg.protocol_version}, "
                                 f"the coordinator {PROTOCOL_VERSION}")
            if msg.declaration != digest:
                raise RunAborted(f"service '{msg.source}' built other service declarations ({msg.declaration}) "
                                 f"than the coordinator ({digest}): different scenario or services table?")
            ready.add(msg.source)
        log.info("all %d services ready", len(ready))

    def _subscribe(self) -> None:
        t = self.topics
        for kind in ("ready", "progress", "error"):
            self.bus.subscribe(t.key(f"svc/*/{kind}"))
        for key in ("clock/grant", "clock/control"):
            self.bus.declare_publisher(t.key(key))
        self.bus.watch_liveliness(t.alive_all)
        self.bus.declare_alive(t.alive(COORDINATOR))

    def run(self) -> CoordinatorResult:
        self._subscribe()
        t0 = time.monotonic()
        n = self.sc.n_ticks
        low = -1
        t_loop = t0
        try:
            self.wait_ready()
            t_loop = time.monotonic()
            self._control(0, "start", "all services ready")
            self._grant(self._until(low))
            bar = tqdm(total=n, desc=f"{self.sc.name}", unit="tick", disable=not self.progress, mininterval=0.5)
            last_move = time.monotonic()
            while low < n - 1:
                wait = 0.1 if self.pacer is None else min(0.1, self.pacer.until_next_s(time.monotonic()) + 1e-4)
                self._events(wait)
                now_low = min(self.done_through.values())
                if now_low > low:
                    bar.update(now_low - low)
                    low, last_move = now_low, time.monotonic()
                    self._pace(low, last_move)
                until = self._until(low)
                if until > self.granted:
                    self._grant(until)
                if now_low <= low and time.monotonic() - last_move > self.stall_timeout_s:
                    culprit = self.plan.graph.blame(self.waiting)
                    raise RunAborted(f"no progress for {self.stall_timeout_s:.0f} s after tick {low}: "
                                     f"waiting on {culprit or 'a cycle of services'} "
                                     f"(blocked: {dict(self.waiting) or 'none reported'})")
            bar.close()
            loop_s = time.monotonic() - t_loop
            late, max_late = 0, 0.0
            if self.pacer is not None:
                self._pacing_report(n - 1, final=True)
                late, max_late = self.pacer.late_ticks, self.pacer.max_late_s
                log.info("wall-clock pacing at %g x: %d of %d ticks late (max %.3f s past their end)",
                         self.pacer.speed, late, n, max_late)
            self._control(n, "stop", "all ticks done")
            self._wait_exit(30.0)
            return CoordinatorResult("complete", "", n, time.monotonic() - t0, loop_s, t_loop - t0, late, max_late)
        except RunAborted as exc:
            k = max(low + 1, 0)
            log.error("run aborted at tick %d: %s", k, exc)
            self._control(k, "abort", str(exc))
            self._wait_exit(15.0)
            return CoordinatorResult("aborted", str(exc), k, time.monotonic() - t0)
        except KeyboardInterrupt as exc:
            self._control(max(low + 1, 0), "abort", f"interrupted ({exc})")
            self._wait_exit(10.0)
            raise
        except BaseException as exc:
            self._control(max(low + 1, 0), "abort", f"coordinator stopped: {type(exc).__name__} {exc}")
            self._wait_exit(10.0)
            raise

    def _wait_exit(self, timeout_s: float) -> None:
        """Give the services time to finish (the recorder closes its MCAP) before the router goes."""
        deadline = time.monotonic() + timeout_s
        while (self.alive & set(self.planned)) and time.monotonic() < deadline:
            try:
                self._events(0.1)
            except RunAborted:
                pass
