"""The process shell every service runs: one Zenoh client session, one loop.

``python -m <module> --service NAME ...`` loads the scenario, expands the services table,
checks the connection graph, builds the core of row NAME and its ``Stepper``, and then:

* start-up: declares the subscriptions derived from the declaration, then its liveliness
  token; waits until the tokens of every service of the run and of the coordinator are
  visible (so every subscription this service publishes to has reached the router), then
  publishes ``ServiceReady`` with the digest of the declarations it built;
* loop: each received message is decoded once with the run's wire limits and admitted or
  refused by the receiving rules (thermalsim.runtime.receiver: run, owner, source, the tick
  window of the coordinator's run-ahead bound, one message per topic and tick); an admitted one is
  offered to the stepper, which runs every tick whose inputs are in, up to the grant, and
  what the core publishes goes out at once (encoded with the same limits). Every
  ``PROGRESS_EVERY_TICKS`` ticks, and whenever it has been idle for ``BLOCKED_REPORT_S``, the
  service reports its progress to the coordinator (what it waits for, if anything).

The session is authenticated as the service (``--credentials``, a 0600 file the launcher
wrote; with TLS ``--ca-certificate``): the router lets it put only on its own keys and
receive only what it reads (docs/security.md). Refused messages are reported rate-limited on
``svc/<name>/error`` (a recorder writes them into its recording) and the service keeps
running. SIGTERM/SIGINT stop it cleanly (the session is closed; a recorder finishes its MCAP
as 'interrupted'). A fatal fault is reported on ``svc/<name>/error`` ("fatal: ...") before the
process exits. Exit codes: thermalsim.exitcodes (an output that cannot be written: 4).
"""
from __future__ import annotations

import argparse
import faulthandler
import logging
import os
import resource
import signal
import sys
import threading
import time
from typing import Any

from pathlib import Path

from thermalsim.building import ConfigError
from thermalsim.exitcodes import ExitCode
from thermalsim.outputs import OutputError
from thermalsim.protocols import ErrorReport, Grant, Progress, RunControl, ServiceReady, Topics, encode
from thermalsim.protocols.limits import WireLimits
from thermalsim.protocols.messages import PROTOCOL_VERSION
from thermalsim.protocols.topics import topic_type
from thermalsim.runtime.access import service_client_config, wire_limits
from thermalsim.runtime.bus import SessionRefused, ZenohBus
from thermalsim.runtime.declare import COORDINATOR, RUN_AHEAD_TICKS
from thermalsim.runtime.plan import Plan, build_plan
from thermalsim.runtime.admission import Reason, summarise_counts
from thermalsim.runtime.receiver import Receiver, Refusal
from thermalsim.runtime.security import SecurityConfigError, read_credential
from thermalsim.runtime.stepper import Rejected, Stepper
from thermalsim.scenario import TICK_S, load_scenario

log = logging.getLogger("thermalsim.shell")

#: a service reports its progress every this many completed ticks (and at the last one)
PROGRESS_EVERY_TICKS = 10
#: a blocked service reports what it waits for after this long, and again this often [s]
BLOCKED_REPORT_S = 2.0
#: on the way out, how long to wait for a step still running in Zenoh's callback thread [s]
STEP_EXIT_WAIT_S = 2.0


class _Interrupted(Exception):
    pass


def _on_signal(signum: int, _frame: Any) -> None:
    raise _Interrupted(signal.Signals(signum).name)


def common_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, help="scenario TOML (path or bundled name)")
    parser.add_argument("--run-id", required=True, help="run id (topic scope)")
    parser.add_argument("--endpoint", required=True, help="coordinator router endpoint, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--credentials", required=True,
                        help="this service's credential file (JSON, mode 0600) written by the launcher")
    parser.add_argument("--ca-certificate", help="the run's CA certificate (a tls/ endpoint)")
    parser.add_argument("--out", help="MCAP output path (recorders only)")
    parser.add_argument("--input-timeout", type=float, default=300.0, help="seconds to wait for a tick's inputs")
    parser.add_argument("--log-level", default="INFO")


class ServiceRunner:
    """One service's loop over its Zenoh session (see the module docstring)."""

    def __init__(self, stepper: Stepper, plan: Plan, bus: ZenohBus, topics: Topics, limits: WireLimits,
                 input_timeout_s: float = 300.0, progress_every_ticks: int = PROGRESS_EVERY_TICKS):
        self.stepper = stepper
        self.spec = stepper.spec
        self.name = stepper.name
        self.plan = plan
        self.graph = plan.graph
        self.bus = bus
        self.topics = topics
        self.limits = limits
        self.input_timeout_s = input_timeout_s
        #: a run paced on the wall clock reports every tick (the coordinator judges each tick's lateness)
        self.progress_every = progress_every_ticks
        self.receiver = Receiver(self.name, topics.run_id, self.graph, limits, records_all=self.spec.records_all)
        self.granted = 0
        self.reported = -1                # the next_tick of the last progress report
        self.blocked_since = time.monotonic()
        self.last_blocked_report = 0.0
        self._early: list[Any] = []
        self._root = topics.root + "/"
        self._suffix_cache: dict[str, tuple[str, Any]] = {}
        self._keep = self.spec.max_lag_ticks
        self._update_window()

    # -- helpers -------------------------------------------------------------------------------
    def publish(self, suffix: str, msg: Any) -> None:
        self.bus.publish(self.topics.key(suffix), encode(msg, limits=self.limits))

    def _now_tick(self) -> int:
        return min(self.stepper.next_tick, self.stepper.n_ticks - 1)

    def _report(self, refusal: Refusal | None) -> None:
        """One refusal report (already rate-limited by the receiver): logged, and recorded by a
        recorder or published on ``svc/<name>/error``."""
        if refusal is None:
            return
        log.warning("%s: refused a message on %s: %s", self.name, refusal.topic, refusal.text)
        if self.spec.records_all:
            self.stepper.record_rejection(refusal.topic, refusal.text)
            return
        k = self._now_tick()
        self.publish(f"svc/{self.name}/error", ErrorReport(
            run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=self.name, topic=refusal.topic,
            reason=refusal.text[:1000]))

    def fatal(self, reason: str) -> None:
        """Tell the coordinator why this process is about to exit (best effort)."""
        k = self._now_tick()
        try:
            self.publish(f"svc/{self.name}/error", ErrorReport(
                run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=self.name,
                topic=f"svc/{self.name}", reason=f"fatal: {reason}"[:1000]))
        except Exception:  # noqa: BLE001 - the session may be gone already
            log.debug("%s: could not publish the fatal report", self.name, exc_info=True)

    def finish_reports(self) -> None:
        """Pending summaries of refused messages, and the totals in the log (end of the run)."""
        for refusal in self.receiver.flush():
            self._report(refusal)
        totals = self.receiver.totals()
        if totals:
            log.warning("%s: refused %d message(s) in all:\n%s", self.name, sum(n for _, n in totals),
                        "\n".join(summarise_counts(totals)))

    def _update_window(self) -> None:
        """Accept ticks from the oldest one still needed to the furthest any genuine publisher
        can be: the grant is at most RUN_AHEAD_TICKS beyond the slowest service's finished
        ticks, and this service is not slower than the slowest. (Not the grant this service
        has seen: a publisher's message can overtake the grant it was computed under.)"""
        st = self.stepper
        first = st.next_tick if self.spec.records_all else max(st.next_tick - self._keep, 0)
        self.receiver.set_window(first, st.next_tick + RUN_AHEAD_TICKS)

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
            # a service's outputs carry the class their declaration names (a new service's topic
            # needs nothing else); the runtime's own topics (clock, svc/...) the protocol's table
            output = self.graph.outputs.get(suffix)
            got = (suffix, output.message if output is not None else topic_type(suffix))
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
        except (KeyError, ValueError):
            self._report(self.receiver.unknown_topic(ev.key[:200], self._now_tick()))
            return None
        if cls is Grant or cls is RunControl:
            msg, refusal = self.receiver.accept_clock(suffix, cls, ev.payload, self._now_tick())
            if msg is None:
                self._report(refusal)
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
        msg, refusal = self.receiver.accept(suffix, cls, ev.payload, self._now_tick())
        if msg is None:
            self._report(refusal)
            return None
        try:
            self.stepper.offer(suffix, msg, ev.payload if self.spec.records_all else None)
        except Rejected as exc:              # a second line of defence: admission refuses these first
            self._report(self.receiver.refuse(msg.source, suffix, Reason.DUPLICATE, str(exc), self._now_tick()))
        return None

    def _advance(self) -> None:
        st = self.stepper
        before = st.next_tick
        for suffix, msg in st.advance(self.granted):
            self.publish(suffix, msg)
        now = time.monotonic()
        if st.next_tick != before:
            self.blocked_since = now
            self._update_window()
            for refusal in self.receiver.summaries(st.next_tick):
                self._report(refusal)
            if (st.next_tick - 1) // self.progress_every != (before - 1) // self.progress_every or st.done:
                self._progress(())
        elif not st.done and now - self.blocked_since > BLOCKED_REPORT_S \
                and now - self.last_blocked_report > BLOCKED_REPORT_S:
            # idle: say exactly where it stands (the coordinator's progress watch relies on
            # it) and, if it is short of inputs rather than of the grant, what it waits for
            waiting = tuple(st.missing()) if st.next_tick < self.granted else ()
            if waiting or self.reported != st.next_tick:
                self.last_blocked_report = now
                self._progress(waiting, now - self.blocked_since)

    def _progress(self, waiting: tuple[str, ...], blocked_s: float = 0.0) -> None:
        nxt = self.stepper.next_tick
        k = max(nxt - 1, 0)
        self.reported = nxt
        self.publish(f"svc/{self.name}/progress", Progress(
            run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=self.name,
            waiting_for=",".join(waiting)[:2000], blocked_s=round(blocked_s, 3), next_tick=nxt))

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

        self.bus.send_from_thread()          # no blocking put in Zenoh's callback thread (bus.py)
        with lock:
            self.bus.deliver_to(on_event)
        try:
            self._direct_main(lock, finished, outcome)
        finally:
            finished.set()                 # callbacks from now on return at once
            self.bus.deliver_to(None)
            # wait for a callback still inside the stepper - unless it is wedged there (the
            # coordinator named it and it is being stopped): then leave without it
            if lock.acquire(timeout=STEP_EXIT_WAIT_S):
                lock.release()
            else:
                log.error("%s: a step is still running after %.0f s (wedged); leaving it", self.name,
                          STEP_EXIT_WAIT_S)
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
    faulthandler.register(signal.SIGUSR1, all_threads=True)   # `kill -USR1 <pid>`: every thread's stack to the log
    status, code = "aborted", int(ExitCode.FAULT)
    stepper: Stepper | None = None
    cpu_ready = _cpu_s()
    try:
        sc = load_scenario(args.scenario)
        plan = build_plan(sc, args.run_id)
        spec = plan.spec(name)
        credential = read_credential(args.credentials)
        config = service_client_config(args.endpoint, credential,
                                       Path(args.ca_certificate) if args.ca_certificate else None)
        core = plan.make_core(name, sc, args.run_id, args.out if spec.records_all else None)
        stepper = Stepper(core, spec, sc.n_ticks, TICK_S)
        with ZenohBus(config) as bus:
            runner = ServiceRunner(stepper, plan, bus, Topics(args.run_id), wire_limits(sc), args.input_timeout,
                                   progress_every_ticks=1 if sc.paced else PROGRESS_EVERY_TICKS)
            try:
                runner.handshake()
                cpu_ready = _cpu_s()
                status = _run_loop(runner, name)
                runner.finish_reports()
            except (_Interrupted, KeyboardInterrupt):
                raise
            except BaseException as exc:
                runner.fatal(str(exc) if isinstance(exc, OutputError) else f"{type(exc).__name__}: {exc}")
                raise
            code = int(ExitCode.OK) if status == "complete" else int(ExitCode.PEER_LOST)
    except _Interrupted as exc:
        log.warning("%s: interrupted by %s", name, exc)
        status, code = "interrupted", int(ExitCode.INTERRUPTED)
    except (ConfigError, SecurityConfigError) as exc:
        log.error("%s: %s", name, exc)
        status, code = "aborted", int(ExitCode.BAD_INPUT)
    except SessionRefused as exc:
        log.error("%s: the run's router at %s refused the session or is unreachable: %s", name, args.endpoint, exc)
        status, code = "aborted", int(ExitCode.PEER_LOST)
    except OutputError as exc:               # disk full, unwritable folder: one line naming the path
        log.error("%s: %s", name, exc)
        status, code = "aborted", int(ExitCode.OUTPUT_ERROR)
    except Exception as exc:
        log.exception("%s failed: %s", name, exc)
        status, code = "aborted", int(ExitCode.FAULT)
    finally:
        # finishing (a recorder: the MCAP's summary and rename) must not be cut short by a
        # second signal - the launcher's SIGTERM often follows the coordinator's abort at once
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if stepper is not None:
            try:
                stepper.finish(status)
                path = getattr(stepper.core, "result_path", None)
                if path is not None:
                    log.info("%s: recording written to %s (%s)", name, path, status)
            except OutputError as exc:
                log.error("%s: while finishing: %s", name, exc)
                code = int(ExitCode.OUTPUT_ERROR)
            except Exception:
                log.exception("%s: error while finishing", name)
        ru = resource.getrusage(resource.RUSAGE_SELF)
        log.info("%s: exit %d (%s); CPU %.2f s user + %.2f s system, %.2f s of it after start-up", name, code,
                 status, ru.ru_utime, ru.ru_stime, _cpu_s() - cpu_ready)
    return code


def _run_loop(runner: ServiceRunner, name: str) -> str:
    profile_dir = os.environ.get("THERMALSIM_PROFILE_DIR")   # developer aid: cProfile each service
    if not profile_dir:
        return runner.loop()
    import cProfile
    prof = cProfile.Profile()
    status = str(prof.runcall(runner.loop))
    prof.dump_stats(os.path.join(profile_dir, f"{name}.prof"))
    return status


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


if __name__ == "__main__":
    sys.exit(serve())
