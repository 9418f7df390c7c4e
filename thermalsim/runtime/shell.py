"""The process shell every service runs: one Zenoh client session, one loop.

``python -m <module> --service NAME ...`` loads the scenario, expands the services table,
checks the connection graph, builds the core of row NAME and its ``Stepper``, and then:

* start-up: declares the subscriptions derived from the declaration, then its liveliness
  token; waits until the tokens of every service of the run and of the coordinator are
  visible (so every subscription this service publishes to has reached the router), then
  publishes ``ServiceReady`` with the digest of the declarations it built;
* loop: each received message is decoded and validated once, checked for its run, its
  simulated time and its owner (the service that declares the topic), and offered to the
  stepper; the stepper then runs every tick whose inputs are in, up to the coordinator's
  grant, and what the core publishes goes out at once. Every ``PROGRESS_EVERY_TICKS`` ticks
  (and while blocked) the service reports its progress to the coordinator.

Malformed messages are rejected with an ErrorReport and the service keeps running.
SIGTERM/SIGINT stop it cleanly (the session is closed; a recorder finishes its MCAP as
'interrupted'). Exit codes: thermalsim.exitcodes.
"""
from __future__ import annotations

import argparse
import logging
import os
import resource
import signal
import sys
import threading
import time
from typing import Any

from thermalsim.building import ConfigError
from thermalsim.exitcodes import ExitCode
from thermalsim.protocols import ErrorReport, Grant, Progress, ProtocolError, RunControl, ServiceReady, Topics, decode
from thermalsim.protocols import encode
from thermalsim.protocols.messages import PROTOCOL_VERSION
from thermalsim.protocols.topics import topic_type
from thermalsim.runtime.bus import ZenohBus
from thermalsim.runtime.declare import COORDINATOR
from thermalsim.runtime.plan import Plan, build_plan
from thermalsim.runtime.stepper import Rejected, Stepper
from thermalsim.scenario import TICK_S, load_scenario

log = logging.getLogger("thermalsim.shell")

#: a service reports its progress every this many completed ticks (and at the last one)
PROGRESS_EVERY_TICKS = 10
#: a blocked service reports what it waits for after this long, and again this often [s]
BLOCKED_REPORT_S = 2.0


class _Interrupted(Exception):
    pass


def _on_signal(signum: int, _frame: Any) -> None:
    raise _Interrupted(signal.Signals(signum).name)


def common_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, help="scenario TOML (path or bundled name)")
    parser.add_argument("--run-id", required=True, help="run id (topic scope)")
    parser.add_argument("--endpoint", required=True, help="coordinator router endpoint, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--out", help="MCAP output path (recorders only)")
    parser.add_argument("--input-timeout", type=float, default=300.0, help="seconds to wait for a tick's inputs")
    parser.add_argument("--log-level", default="INFO")


class ServiceRunner:
    """One service's loop over its Zenoh session (see the module docstring)."""

    def __init__(self, stepper: Stepper, plan: Plan, bus: ZenohBus, topics: Topics, input_timeout_s: float = 300.0,
                 progress_every_ticks: int = PROGRESS_EVERY_TICKS):
        self.stepper = stepper
        self.spec = stepper.spec
        self.name = stepper.name
        self.plan = plan
        self.graph = plan.graph
        self.bus = bus
        self.topics = topics
        self.input_timeout_s = input_timeout_s
        #: a run paced on the wall clock reports every tick (the coordinator judges each tick's lateness)
        self.progress_every = progress_every_ticks
        self.granted = 0
        self.reported = -1
        self.blocked_since = time.monotonic()
        self.last_blocked_report = 0.0
        self._early: list[Any] = []
        self._root = topics.root + "/"
        self._suffix_cache: dict[str, tuple[str, Any]] = {}

    # -- helpers -------------------------------------------------------------------------------
    def publish(self, suffix: str, msg: Any) -> None:
        self.bus.publish(self.topics.key(suffix), encode(msg))

    def _reject(self, topic: str, reason: str) -> None:
        log.warning("%s: rejected message on %s: %s", self.name, topic, reason)
        if self.spec.records_all:
            self.stepper.record_rejection(topic, reason)
            return
        k = min(self.stepper.next_tick, self.stepper.n_ticks - 1)
        self.publish(f"svc/{self.name}/error", ErrorReport(
            run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=self.name, topic=topic,
            reason=reason[:1000]))

    def handshake(self, timeout_s: float = 60.0) -> None:
        t = self.topics
        subs = {t.all if p == "**" else t.key(p) for p in self.spec.subscriptions()}
        if t.all not in subs:
            subs |= {t.grant, t.control}
        for key in sorted(subs):
            self.bus.subscribe(key)
        for out in self.spec.outputs:
            self.bus.declare_publisher(t.key(out.topic))
        self.bus.watch_liveliness(t.alive_all)
        self.bus.declare_alive(t.alive(self.name))
        need = set(self.plan.names) | {COORDINATOR}
        alive: set[str] = set()
        deadline = time.monotonic() + timeout_s
        while not need <= alive:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.name}: peers not present after {timeout_s:.0f} s: {sorted(need - alive)}")
            ev = self.bus.recv(0.2)
            if ev is None:
                continue
            if ev.kind == "alive":
                alive.add(ev.key.rsplit("/", 1)[1])
            elif ev.kind == "dead":
                alive.discard(ev.key.rsplit("/", 1)[1])
            else:
                self._early.append(ev)
        self.publish(f"svc/{self.name}/ready", ServiceReady(
            run_id=t.run_id, tick=0, sim_time_s=0, source=self.name, role=self.spec.role,
            protocol_version=PROTOCOL_VERSION, declaration=self.graph.digest()))
        log.info("%s: ready (%d peers present)", self.name, len(alive))

    def _classify(self, key: str) -> tuple[str, Any]:
        got = self._suffix_cache.get(key)
        if got is None:
            if not key.startswith(self._root):
                raise ValueError(f"key {key!r} is not in run {self.topics.run_id!r}")
            suffix = key[len(self._root):]
            got = (suffix, topic_type(suffix))
            if len(self._suffix_cache) < 10000:
                self._suffix_cache[key] = got
        return got

    def _handle(self, ev: Any) -> str | None:
        """Process one bus event; returns a final status when the run ends."""
        if ev.kind == "dead":
            if ev.key.rsplit("/", 1)[1] == COORDINATOR:
                log.error("%s: coordinator is gone; stopping", self.name)
                return "aborted"
            return None
        if ev.kind == "alive":
            return None
        try:
            suffix, cls = self._classify(ev.key)
        except (KeyError, ValueError) as exc:
            self._reject(ev.key, str(exc))
            return None
        if cls is Grant or cls is RunControl:
            try:
                msg: Any = decode(ev.payload, cls)
            except ProtocolError as exc:
                self._reject(suffix, str(exc))
                return None
            if msg.source != COORDINATOR or msg.run_id != self.topics.run_id:
                self._reject(suffix, f"{cls.SCHEMA_NAME} from {msg.source!r}, not this run's coordinator")
                return None
            if isinstance(msg, Grant):
                self.granted = max(self.granted, msg.until_tick)
                return None
            if msg.kind in ("stop", "abort"):
                log.info("%s: run %s (%s)", self.name, msg.kind, msg.reason)
                if msg.kind == "stop":
                    return "complete"
                return "interrupted" if msg.reason.startswith("interrupted") else "aborted"
            return None
        output = self.graph.outputs.get(suffix)
        if output is not None and not output.recorded:
            return None                      # another service's control plane (a recorder sees '**')
        try:
            msg = decode(ev.payload, cls)
            if msg.run_id != self.topics.run_id:
                raise ProtocolError(cls.SCHEMA_NAME, "run_id", f"{msg.run_id!r} is not this run ({self.topics.run_id!r})")
            if msg.sim_time_s != msg.tick * TICK_S:
                raise ProtocolError(cls.SCHEMA_NAME, "sim_time_s", f"{msg.sim_time_s} != tick*{TICK_S}")
            owner = self.graph.owner_of(suffix)
            if owner is None:
                raise ProtocolError(cls.SCHEMA_NAME, "<topic>", f"no service of this run declares {suffix!r}")
            if msg.source != owner:
                raise ProtocolError(cls.SCHEMA_NAME, "source", f"{msg.source!r} does not own {suffix!r} ({owner!r} does)")
            self.stepper.offer(suffix, msg, ev.payload if self.spec.records_all else None)
        except (ProtocolError, Rejected) as exc:
            self._reject(suffix, str(exc))
        return None

    def _advance(self) -> None:
        st = self.stepper
        before = st.next_tick
        for suffix, msg in st.advance(self.granted):
            self.publish(suffix, msg)
        now = time.monotonic()
        if st.next_tick != before:
            self.blocked_since = now
            last = st.next_tick - 1
            if last // self.progress_every != (before - 1) // self.progress_every or st.done:
                self._progress(last, (), 0.0)
        elif not st.done and st.next_tick < self.granted and now - self.blocked_since > BLOCKED_REPORT_S \
                and now - self.last_blocked_report > BLOCKED_REPORT_S:
            self.last_blocked_report = now
            self._progress(st.next_tick - 1, tuple(st.missing()), now - self.blocked_since)

    def _progress(self, tick: int, waiting: tuple[str, ...], blocked_s: float) -> None:
        k = max(tick, 0)
        self.reported = max(self.reported, tick)
        self.publish(f"svc/{self.name}/progress", Progress(
            run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=self.name,
            waiting_for=",".join(waiting)[:2000], blocked_s=round(blocked_s, 3)))

    def loop(self) -> str:
        """Step in the main thread over the queue (long steps) or in the receive thread."""
        if self.spec.long_steps or os.environ.get("THERMALSIM_PROFILE_DIR"):
            return self._loop_queued()
        return self._loop_direct()

    def _check_timeout(self) -> None:
        st = self.stepper
        if not st.done and st.next_tick < self.granted and \
                time.monotonic() - self.blocked_since > self.input_timeout_s:
            raise TimeoutError(f"{self.name}: tick {st.next_tick}: inputs missing after "
                               f"{self.input_timeout_s:.0f} s: {st.missing()}")

    def _loop_direct(self) -> str:
        lock = threading.Lock()
        finished = threading.Event()
        outcome: dict[str, Any] = {}

        def on_event(ev: Any) -> None:
            with lock:
                if finished.is_set():
                    return
                try:
                    status = self._handle(ev)
                    if status:
                        outcome["status"] = status
                        finished.set()
                        return
                    self._advance()
                except BaseException as exc:   # surfaces in the main thread
                    outcome["error"] = exc
                    finished.set()

        with lock:
            self.bus.deliver_to(on_event)
        try:
            self._direct_main(lock, finished, outcome)
        finally:
            finished.set()                 # callbacks from now on return at once
            self.bus.deliver_to(None)
            with lock:                     # wait for a callback still inside the stepper
                pass
        if "error" in outcome:
            raise outcome["error"]
        return str(outcome["status"])

    def _direct_main(self, lock: threading.Lock, finished: threading.Event, outcome: dict[str, Any]) -> None:
        """The main thread's part of direct delivery: the periodic checks (and the queue)."""
        while True:
            with lock:
                if not finished.is_set():
                    try:
                        for ev in [*self._early, *self._drain()]:    # anything queued before the switch
                            status = self._handle(ev)
                            if status:
                                outcome["status"] = status
                                finished.set()
                                break
                        self._early.clear()
                        if not finished.is_set():
                            self._advance()
                            self._check_timeout()
                    except BaseException as exc:
                        outcome["error"] = exc
                        finished.set()
            if finished.wait(0.2):
                return

    def _drain(self) -> list[Any]:
        out = []
        ev = self.bus.recv(0.0)
        while ev is not None:
            out.append(ev)
            ev = self.bus.recv(0.0)
        return out

    def _loop_queued(self) -> str:
        for ev in self._early:
            status = self._handle(ev)
            if status:
                return status
        self._early.clear()
        while True:
            ev = self.bus.recv(0.2)
            while ev is not None:
                status = self._handle(ev)
                if status:
                    return status
                ev = self.bus.recv(0.0)     # drain what is already queued before stepping
            self._advance()
            self._check_timeout()


def serve(argv: list[str] | None = None, default_service: str | None = None) -> int:
    """Entry point of every service process: ``python -m <module> --service NAME ...``
    (``default_service``: the name when ``--service`` is not given, e.g. "plant")."""
    parser = argparse.ArgumentParser(prog=f"thermalsim service {default_service or ''}".strip(),
                                     description="Run one ThermalSim service process (started by `thermalsim run`).")
    common_args(parser)
    parser.add_argument("--service", required=default_service is None, default=default_service,
                        help="the service's name in the run's services table"
                             + (f" (default {default_service})" if default_service else ""))
    args = parser.parse_args(argv)
    name = args.service
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.INFO),
                        format=f"%(asctime)s {name} %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    status, code = "aborted", int(ExitCode.FAULT)
    stepper: Stepper | None = None
    cpu_ready = _cpu_s()
    try:
        sc = load_scenario(args.scenario)
        plan = build_plan(sc, args.run_id)
        spec = plan.spec(name)
        core = plan.make_core(name, sc, args.run_id, args.out if spec.records_all else None)
        stepper = Stepper(core, spec, sc.n_ticks, TICK_S)
        with ZenohBus(os.environ.get("THERMALSIM_ZENOH_MODE", "client"), args.endpoint) as bus:
            runner = ServiceRunner(stepper, plan, bus, Topics(args.run_id), args.input_timeout,
                                   progress_every_ticks=1 if sc.paced else PROGRESS_EVERY_TICKS)
            runner.handshake()
            cpu_ready = _cpu_s()
            profile_dir = os.environ.get("THERMALSIM_PROFILE_DIR")   # developer aid: cProfile each service
            if profile_dir:
                import cProfile
                prof = cProfile.Profile()
                status = prof.runcall(runner.loop)
                prof.dump_stats(os.path.join(profile_dir, f"{name}.prof"))
            else:
                status = runner.loop()
            code = int(ExitCode.OK) if status == "complete" else int(ExitCode.PEER_LOST)
    except _Interrupted as exc:
        log.warning("%s: interrupted by %s", name, exc)
        status, code = "interrupted", int(ExitCode.INTERRUPTED)
    except ConfigError as exc:
        log.error("%s: %s", name, exc)
        status, code = "aborted", int(ExitCode.BAD_INPUT)
    except Exception as exc:
        log.exception("%s failed: %s", name, exc)
        status, code = "aborted", int(ExitCode.FAULT)
    finally:
        if stepper is not None:
            try:
                stepper.finish(status)
                path = getattr(stepper.core, "result_path", None)
                if path is not None:
                    log.info("%s: recording written to %s (%s)", name, path, status)
            except Exception:
                log.exception("%s: error while finishing", name)
        ru = resource.getrusage(resource.RUSAGE_SELF)
        log.info("%s: exit %d (%s); CPU %.2f s user + %.2f s system, %.2f s of it after start-up", name, code,
                 status, ru.ru_utime, ru.ru_stime, _cpu_s() - cpu_ready)
    return code


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


if __name__ == "__main__":
    sys.exit(serve())
