"""Coordinator: the run's clock. It starts the run when every service is present, bounds how
far anyone runs ahead, watches progress, and stops (or aborts) the run.

No barrier: determinism comes from the dataflow (every service steps tick k once the inputs
its declaration requires are in), so the coordinator only grants a window - every tick below
``until_tick`` may be computed - and moves it on as the slowest service reports progress
(``svc/<name>/progress`` every few ticks, and whenever a service has been idle for a moment).
The slowest service is the recorder, downstream of everyone, so a recorded tick is a
completed one. The run stops once every service has completed the last tick.

Stalls. A ``ProgressWatch`` (thermalsim.runtime.progress) knows from the declarations which
upstream ticks each service's next tick needs (``RunGraph.progress_needs``). A service that has
had all of them for longer than its deadline - the scenario's ``bus.progress_grace_s`` plus its
longest declared step (the MPC's wall-clock safety net, twice) - is named and the run aborted;
services waiting on it, directly or through others, are listed as waiting and never blamed
(so a SIGSTOPped or wedged process is named, not the first peer to notice). Checked about
once a second, so a stalled service is named within a few seconds of its deadline. If no tick
completes for ``stall_timeout_s`` although nobody is past a deadline (a cycle of services
waiting on each other), the run is aborted naming the service the others wait on.

A service whose liveliness token disappears (crash, ``kill -9``, or its session's lease
expired: Zenoh reports it within about 0.5 s, a stopped process after ~10 s) aborts the run at
once, naming the service and what it last reported as fatal; every service then stops and the
recorder finishes its MCAP as 'aborted'.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

from tqdm import tqdm

from thermalsim.protocols import Grant, Progress, ProtocolError, RunControl, ServiceReady, Topics, decode, encode
from thermalsim.protocols.messages import PacingReport
from thermalsim.protocols.limits import WireLimits
from thermalsim.protocols.messages import PROTOCOL_VERSION, ErrorReport
from thermalsim.runtime.admission import RejectionLog
from thermalsim.runtime.bus import ZenohBus
from thermalsim.runtime.declare import COORDINATOR, RUN_AHEAD_TICKS
from thermalsim.runtime.plan import Plan
from thermalsim.runtime.progress import ProgressWatch, deadlines
from thermalsim.scenario import TICK_S, Scenario
from thermalsim.services.coordinator.pacing import WallClockPacer

log = logging.getLogger("thermalsim.coordinator")

#: how far (ticks) any service may run ahead of the slowest one
WINDOW_TICKS = RUN_AHEAD_TICKS
#: how often the progress deadlines are checked [s]
CHECK_EVERY_S = 1.0
#: a declared longest step counts this many times in the deadline (a wall-clock safety net is
#: checked between solver calls, so a step can outlast it by the call under way)
LONGEST_STEP_FACTOR = 2.0


class RunAborted(RuntimeError):
    def __init__(self, reason: str, blamed: tuple[str, ...] = ()):
        super().__init__(reason)
        self.blamed = blamed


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
    blamed: list[str] = field(default_factory=list)    # the service(s) an abort names
    fatal: dict[str, str] = field(default_factory=dict)  # what a service reported before it exited


def progress_deadlines(plan: Plan, grace_s: float) -> dict[str, float]:
    """Per service: how long it may hold every input of its next tick without finishing it [s]."""
    longest = {s.name: LONGEST_STEP_FACTOR * s.longest_step_s for s in plan.graph.specs if s.longest_step_s > 0}
    return deadlines(list(plan.names), longest, grace_s)


class Coordinator:
    def __init__(self, sc: Scenario, run_id: str, bus: ZenohBus, plan: Plan, limits: WireLimits, *,
                 ready_timeout_s: float = 90.0, stall_timeout_s: float = 600.0, progress: bool = True,
                 window_ticks: int = WINDOW_TICKS, progress_grace_s: float | None = None):
        self.sc = sc
        self.topics = Topics(run_id)
        self.bus = bus
        self.plan = plan
        self.limits = limits
        self.planned = list(plan.names)
        self.ready_timeout_s = ready_timeout_s
        self.stall_timeout_s = stall_timeout_s
        self.progress = progress
        self.window_ticks = window_ticks
        grace = sc.bus.progress_grace_s if progress_grace_s is None else progress_grace_s
        self.deadline_s = progress_deadlines(plan, grace)
        self.alive: set[str] = set()
        self.waiting: dict[str, tuple[str, ...]] = {}
        self.fatal: dict[str, str] = {}
        self.granted = 0
        #: wall-clock pacing (services/coordinator/pacing.py); None: logical time
        self.pacer = WallClockPacer(sc.pacing_speed, TICK_S) if sc.paced else None
        #: the service in the plant's place: the wall time it completes tick 0 is pacing's origin
        self.pace_origin_service = plan.graph.owner_of("plant/rooms") if self.pacer is not None else None
        self.pace_origin_s: float | None = None
        #: a plant's place without model state (no plant/state) is a building - the BMS adapter - which
        #: paces itself on the building's clock: the coordinator then measures lateness, never holds it back
        self.building_paces = self.pace_origin_service is not None and plan.graph.owner_of("plant/state") is None
        self.watch: ProgressWatch | None = None
        # reports of refused messages: rate-limited in this log too (a thief of a service's
        # credential can flood that service's own error topic)
        self.reports = RejectionLog(first_n=3, interval=30.0)

    # -- publishing ----------------------------------------------------------------------------
    def _publish(self, suffix: str, msg: object) -> None:
        self.bus.publish(self.topics.key(suffix), encode(msg, limits=self.limits))

    def _control(self, tick: int, kind: str, reason: str) -> None:
        self._publish("clock/control", RunControl(run_id=self.topics.run_id, tick=tick, sim_time_s=tick * TICK_S,
                                                  source=COORDINATOR, kind=kind, reason=reason[:4000]))

    def _grant(self, until: int, low: int) -> None:
        self.granted = until
        k = max(low, 0)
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

    # -- receiving -----------------------------------------------------------------------------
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
                    raise RunAborted(self._gone(name), (name,))
            return None
        suffix = self.topics.suffix(ev.key)
        parts = suffix.split("/")
        if len(parts) != 3 or parts[0] != "svc" or self.plan.graph.owner_of(suffix) != parts[1]:
            self._note(ev.key[:200], "unknown-topic", "no service of this run owns it")
            return None
        try:
            if parts[2] == "ready":
                return decode(ev.payload, ServiceReady, limits=self.limits)
            if parts[2] == "progress":
                self._on_progress(decode(ev.payload, Progress, limits=self.limits), parts[1])
            elif parts[2] == "error":
                self._on_error(decode(ev.payload, ErrorReport, limits=self.limits), parts[1])
        except ProtocolError as exc:
            self._note(suffix, "malformed", str(exc))
        return None

    def _until(self, low: int) -> int:
        """The grant: the window past the slowest service, and (paced) no tick before it is due."""
        until = min(low + 1 + self.window_ticks, self.sc.n_ticks)
        if self.pacer is not None and not self.building_paces:
            until = min(until, self.pacer.grantable(time.monotonic()))
        return until

    def _on_progress(self, msg: Progress, owner: str) -> None:
        if msg.source != owner or msg.run_id != self.topics.run_id:
            self._note(f"svc/{owner}/progress", "wrong-source", f"source {msg.source[:64]!r}")
            return
        if self.watch is not None and msg.next_tick <= self.sc.n_ticks:
            self.watch.finished(owner, msg.next_tick - 1, time.monotonic())
        self._note_pace_origin(owner, msg.next_tick - 1)
        if msg.waiting_for:
            self.waiting[owner] = tuple(t.split("@", 1)[0] for t in msg.waiting_for.split(","))
            log.info("%s blocked %.1f s at tick %d waiting for %s", owner, msg.blocked_s, msg.next_tick,
                     msg.waiting_for)
        else:
            self.waiting.pop(owner, None)

    def _on_error(self, rep: ErrorReport, owner: str) -> None:
        if rep.source != owner:
            self._note(f"svc/{owner}/error", "wrong-source", f"source {rep.source[:64]!r}")
            return
        if rep.reason.startswith("fatal:"):
            if owner not in self.fatal:
                log.error("service %s reports a fatal fault: %s", owner, rep.reason[6:].strip())
            self.fatal[owner] = rep.reason[6:].strip()
            return
        self._note(rep.topic, f"refused by {owner}", rep.reason)

    def _note(self, topic: str, what: str, detail: str) -> None:
        """Log a refused message or a report of one - rate-limited (wall clock: this log is not
        part of any recording)."""
        now = time.monotonic()
        rep = self.reports.record(COORDINATOR, topic, what, detail, now)
        if rep is not None:
            log.warning("%s on %s: %s", what, rep.topic, rep.detail)
        for s in self.reports.due(now) if self.reports.pending else ():
            log.warning("%s", s.text())

    def _gone(self, name: str) -> str:
        text = (f"service '{name}' died or became unreachable: its liveliness token disappeared (the process "
                "crashed or was killed, or it was stopped or unreachable for longer than Zenoh's lease of ~10 s)")
        if name in self.fatal:
            text += f"; it reported: {self.fatal[name]}"
        return text

    # -- the run -------------------------------------------------------------------------------
    def wait_ready(self) -> None:
        ready: set[str] = set()
        digest = self.plan.graph.digest()
        deadline = time.monotonic() + self.ready_timeout_s
        while ready != set(self.planned):
            if time.monotonic() > deadline:
                missing = sorted(set(self.planned) - ready)
                raise RunAborted(f"services not ready after {self.ready_timeout_s:.0f} s: {missing}", tuple(missing))
            msg = self._events(0.2)
            if msg is None:
                continue
            if msg.source not in self.planned or msg.run_id != self.topics.run_id:
                continue
            if msg.protocol_version != PROTOCOL_VERSION:
                raise RunAborted(f"service '{msg.source}' speaks protocol {msg.protocol_version}, "
                                 f"the coordinator {PROTOCOL_VERSION}", (msg.source,))
            if msg.declaration != digest:
                raise RunAborted(f"service '{msg.source}' built other service declarations ({msg.declaration}) "
                                 f"than the coordinator ({digest}): different scenario or services table?",
                                 (msg.source,))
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

    def _check_stall(self, watch: ProgressWatch, low: int, last_move: float, now: float) -> None:
        stall = watch.check(now)
        if stall is not None:
            notes = [f"{s} reports waiting for {', '.join(self.waiting[s])}" for s in stall.wedged if s in self.waiting]
            deadline = ", ".join(f"{s} {self.deadline_s[s]:.0f} s" for s in stall.wedged)
            raise RunAborted(f"progress deadline passed ({deadline}): {stall.message()}"
                             + (f" ({'; '.join(notes)})" if notes else ""), stall.wedged)
        if now - last_move > self.stall_timeout_s:
            culprit = self.plan.graph.blame(self.waiting)
            raise RunAborted(f"no progress for {self.stall_timeout_s:.0f} s after tick {low}: "
                             f"waiting on {culprit or 'a cycle of services'} "
                             f"(blocked: {dict(self.waiting) or 'none reported'})", (culprit,) if culprit else ())

    def run(self) -> CoordinatorResult:
        self._subscribe()
        t0 = time.monotonic()
        n = self.sc.n_ticks
        low = -1
        t_loop = t0
        try:
            self.wait_ready()
            t_loop = time.monotonic()
            needs = self.plan.graph.progress_needs()
            watch = self.watch = ProgressWatch(needs, self.deadline_s, n, t_loop, max_ahead=self.window_ticks - 1)
            slow = {s: d for s, d in self.deadline_s.items() if d > min(self.deadline_s.values())}
            log.info("progress deadline %.0f s%s", min(self.deadline_s.values()),
                     f" ({', '.join(f'{s} {d:.0f} s' for s, d in slow.items())})" if slow else "")
            self._control(0, "start", "all services ready")
            self._grant(self._until(low), low)
            bar = tqdm(total=n, desc=f"{self.sc.name}", unit="tick", disable=not self.progress, mininterval=0.5)
            last_move = last_check = time.monotonic()
            while low < n - 1:
                wait = 0.1 if self.pacer is None else min(0.1, self.pacer.until_next_s(time.monotonic()) + 1e-4)
                self._events(wait)
                now_low = min(watch.done.values())
                now = time.monotonic()
                if now_low > low:
                    bar.update(now_low - low)
                    low, last_move = now_low, now
                    self._pace(low, now)
                until = self._until(low)
                if until > self.granted:
                    self._grant(until, low)
                if now - last_check >= CHECK_EVERY_S:
                    last_check = now
                    self._check_stall(watch, low, last_move, now)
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
            self._flush_reports()
            return CoordinatorResult("complete", "", n, time.monotonic() - t0, loop_s, t_loop - t0, late, max_late,
                                     fatal=dict(self.fatal))
        except RunAborted as exc:
            k = max(low + 1, 0)
            log.error("run aborted at tick %d: %s", k, exc)
            self._control(k, "abort", str(exc))
            self._wait_exit(15.0, ignore=exc.blamed)
            self._flush_reports()
            return CoordinatorResult("aborted", str(exc), k, time.monotonic() - t0, blamed=list(exc.blamed),
                                     fatal=dict(self.fatal))
        except KeyboardInterrupt as exc:
            self._control(max(low + 1, 0), "abort", f"interrupted ({exc})")
            self._wait_exit(10.0)
            raise
        except BaseException as exc:
            self._control(max(low + 1, 0), "abort", f"coordinator stopped: {type(exc).__name__} {exc}")
            self._wait_exit(10.0)
            raise

    def _flush_reports(self) -> None:
        for s in self.reports.flush():
            log.warning("%s", s.text())

    def _wait_exit(self, timeout_s: float, ignore: tuple[str, ...] = ()) -> None:
        """Give the services time to finish (the recorder closes its MCAP) before the router
        goes; a blamed service (wedged, stopped) is not waited for: it will not stop by itself."""
        deadline = time.monotonic() + timeout_s
        waiting_for = set(self.planned) - set(ignore)
        while (self.alive & waiting_for) and time.monotonic() < deadline:
            try:
                self._events(0.1)
            except RunAborted:
                pass
