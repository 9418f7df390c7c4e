"""The process shell every service runs: one Zenoh client session, one loop.

Start-up handshake: declare subscriptions, then the liveliness token; wait until the tokens
of every planned service and of the coordinator are visible (so every subscription this
service publishes to has reached the router), then publish ``ServiceReady``. The loop then
reacts to ticks and messages; malformed messages are rejected with an ErrorReport and the
service keeps running. SIGTERM/SIGINT stop it cleanly (the session is closed; the logger
finishes its MCAP as 'interrupted').
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Any

from thermalsim.protocols import (
    ErrorReport, ProtocolError, RunControl, ServiceDone, ServiceReady, Tick, Topics, decode, encode, topic_type,
)
from thermalsim.protocols.messages import PROTOCOL_VERSION
from thermalsim.runtime.bus import ZenohBus
from thermalsim.runtime.core import InboxError, ServiceCore
from thermalsim.runtime.plan import COORDINATOR, make_core, service_names
from thermalsim.scenario import TICK_S, load_scenario

log = logging.getLogger("thermalsim.shell")

EXIT_OK, EXIT_ERROR, EXIT_PEER_LOST, EXIT_INTERRUPTED = 0, 2, 3, 130


class _Interrupted(Exception):
    pass


def _on_signal(signum: int, _frame: Any) -> None:
    raise _Interrupted(signal.Signals(signum).name)


def common_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, help="scenario TOML (path or bundled name)")
    parser.add_argument("--run-id", required=True, help="run id (topic scope)")
    parser.add_argument("--endpoint", required=True, help="coordinator router endpoint, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--out", help="MCAP output path (logger only)")
    parser.add_argument("--input-timeout", type=float, default=300.0, help="seconds to wait for a tick's inputs")
    parser.add_argument("--log-level", default="INFO")


class ServiceRunner:
    def __init__(self, core: ServiceCore, bus: ZenohBus, topics: Topics, planned: list[str],
                 input_timeout_s: float = 300.0):
        self.core = core
        self.bus = bus
        self.topics = topics
        self.planned = planned
        self.input_timeout_s = input_timeout_s
        self.is_logger = core.role == "logger"
        self.current: int | None = None
        self.stepped = True
        self.published = 0
        self.deferred_errors: list[ErrorReport] = []
        self.wait_start = time.monotonic()

    # -- helpers -------------------------------------------------------------------------------
    def publish(self, suffix: str, msg: Any) -> None:
        self.bus.publish(self.topics.key(suffix), encode(msg))

    def _error(self, topic: str, reason: str) -> None:
        log.warning("%s: rejected message on %s: %s", self.core.name, topic, reason)
        tick = self.current if self.current is not None else 0
        if self.is_logger:
            self.core.record_rejected(topic, reason)  # type: ignore[attr-defined]
            return
        rep = ErrorReport(run_id=self.topics.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.core.name,
                          topic=topic, reason=reason[:1000])
        if self.current is not None and not self.stepped:
            self.publish(f"svc/{self.core.name}/error", rep)
            self.published += 1
        else:
            self.deferred_errors.append(rep)

    def handshake(self, timeout_s: float = 60.0) -> None:
        core, t = self.core, self.topics
        subs = set()
        for pattern in core.subscriptions:
            subs.add(t.all if pattern == "**" else t.key(pattern))
        if t.all not in subs:
            subs |= {t.tick, t.control}
        for key in sorted(subs):
            self.bus.subscribe(key)
        self.bus.watch_liveliness(t.alive_all)
        self.bus.declare_alive(t.alive(core.name))
        need = set(self.planned) | {COORDINATOR}
        alive: set[str] = set()
        early: list[Any] = []
        deadline = time.monotonic() + timeout_s
        while not need <= alive:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{core.name}: peers not present after {timeout_s:.0f} s: {sorted(need - alive)}")
            ev = self.bus.recv(0.2)
            if ev is None:
                continue
            if ev.kind == "alive":
                alive.add(ev.key.rsplit("/", 1)[1])
            elif ev.kind == "dead":
                alive.discard(ev.key.rsplit("/", 1)[1])
            else:
                early.append(ev)
        self._early = early
        self.publish(f"svc/{core.name}/ready", ServiceReady(
            run_id=t.run_id, tick=0, sim_time_s=0, source=core.name, role=core.role, protocol_version=PROTOCOL_VERSION))
        log.info("%s: ready (%d peers present)", core.name, len(alive))

    def _try_step_logger(self) -> None:
        """The logger may run behind the clock: write every complete tick, in order."""
        core = self.core
        while core.ready(core.written_through + 1):  # type: ignore[attr-defined]
            k = core.written_through + 1  # type: ignore[attr-defined]
            core.step(k)
            self.publish(f"svc/{core.name}/done", ServiceDone(
                run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=core.name, n_published=0))

    def _try_step(self) -> None:
        if self.is_logger:
            self._try_step_logger()
            return
        k = self.current
        if k is None or self.stepped or not self.core.ready(k):
            return
        outs = self.core.step(k)
        for suffix, msg in outs:
            self.publish(suffix, msg)
        self.published += len(outs)
        self.publish(f"svc/{self.core.name}/done", ServiceDone(
            run_id=self.topics.run_id, tick=k, sim_time_s=k * TICK_S, source=self.core.name,
            n_published=self.published))
        self.core.after_tick(k)
        self.stepped = True

    def _handle(self, ev: Any) -> str | None:
        """Process one bus event; returns a final status when the run ends."""
        if ev.kind == "dead":
            who = ev.key.rsplit("/", 1)[1]
            if who == COORDINATOR:
                log.error("%s: coordinator is gone; stopping", self.core.name)
                return "aborted"
            return None
        if ev.kind == "alive":
            return None
        try:
            suffix = self.topics.suffix(ev.key)
            cls = topic_type(suffix)
        except (KeyError, ValueError) as exc:
            self._error(ev.key, str(exc))
            return None
        try:
            msg = decode(ev.payload, cls)
            if msg.run_id != self.topics.run_id:
                raise ProtocolError(cls.SCHEMA_NAME, "run_id", f"{msg.run_id!r} is not this run ({self.topics.run_id!r})")
            if msg.sim_time_s != msg.tick * TICK_S:
                raise ProtocolError(cls.SCHEMA_NAME, "sim_time_s", f"{msg.sim_time_s} != tick*{TICK_S}")
        except ProtocolError as exc:
            self._error(suffix, str(exc))
            return None
        if isinstance(msg, Tick):
            if msg.source != COORDINATOR:
                self._error(suffix, f"tick from {msg.source!r}, not the coordinator")
                return None
            if self.is_logger:
                self.core.accept_raw(suffix, msg, ev.payload)  # type: ignore[attr-defined]
                self.current = msg.tick
                return None
            self.current, self.stepped, self.published = msg.tick, False, 0
            self.wait_start = time.monotonic()
            for rep in self.deferred_errors:   # rejected after our last 'done': count them in this tick
                self.publish(f"svc/{self.core.name}/error",
                             dataclasses.replace(rep, tick=msg.tick, sim_time_s=msg.sim_time_s))
                self.published += 1
            self.deferred_errors.clear()
            outs = self.core.release(msg.tick)
            for s, m in outs:
                self.publish(s, m)
            self.published += len(outs)
        elif isinstance(msg, RunControl):
            if msg.kind in ("stop", "abort"):
                log.info("%s: run %s (%s)", self.core.name, msg.kind, msg.reason)
                if msg.kind == "stop":
                    return "complete"
                return "interrupted" if msg.reason.startswith("interrupted") else "aborted"
            return None
        elif self.is_logger:
            self.core.accept_raw(suffix, msg, ev.payload)  # type: ignore[attr-defined]
        elif isinstance(msg, (ServiceReady, ServiceDone)):
            return None
        else:
            try:
                self.core.accept(suffix, msg)
            except InboxError as exc:
                self._error(suffix, str(exc))
        return None

    def loop(self) -> str:
        for ev in self._early:
            status = self._handle(ev)
            if status:
                return status
        while True:
            ev = self.bus.recv(0.2)
            if ev is not None:
                status = self._handle(ev)
                if status:
                    return status
            self._try_step()
            if (not self.is_logger and self.current is not None and not self.stepped
                    and time.monotonic() - self.wait_start > self.input_timeout_s):
                missing = self.core.inbox.missing(self.core.required(self.current), self.current)
                raise TimeoutError(f"{self.core.name}: tick {self.current}: inputs missing after "
                                   f"{self.input_timeout_s:.0f} s: {missing}")


def serve(service: str | None = None, argv: list[str] | None = None) -> int:
    """Entry point of ``python -m thermalsim.services.<name>``."""
    parser = argparse.ArgumentParser(prog=f"thermalsim.services.{service or '<name>'}",
                                     description="Run one ThermalSim service process (started by `thermalsim run`).")
    common_args(parser)
    if service is None or service == "spot":
        parser.add_argument("--service", required=True, help="service name, e.g. spot-room1")
    args = parser.parse_args(argv)
    name = getattr(args, "service", None) or service
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.INFO),
                        format=f"%(asctime)s {name} %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    status, code = "aborted", EXIT_ERROR
    core: ServiceCore | None = None
    try:
        sc = load_scenario(args.scenario)
        core = make_core(name, sc, args.run_id, args.out)
        with ZenohBus("client", args.endpoint) as bus:
            runner = ServiceRunner(core, bus, Topics(args.run_id), service_names(sc), args.input_timeout)
            runner.handshake()
            status = runner.loop()
            code = EXIT_OK if status == "complete" else EXIT_PEER_LOST
    except _Interrupted as exc:
        log.warning("%s: interrupted by %s", name, exc)
        status, code = "interrupted", EXIT_INTERRUPTED
    except Exception as exc:
        log.exception("%s failed: %s", name, exc)
        status, code = "aborted", EXIT_ERROR
    finally:
        if core is not None:
            try:
                core.finish()
                if core.role == "logger":
                    path = core.finish_recording(status)  # type: ignore[attr-defined]
                    log.info("logger: recording written to %s (%s)", path, status)
            except Exception:
                log.exception("%s: error while finishing", name)
    return code
