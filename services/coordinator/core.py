"""Coordinator: starts the run when every service is present, releases ticks in lockstep and
stops (or aborts) the run.

Tick k is released only after every simulation service has published ``done`` for tick k-1;
the logger may lag by at most ``logger_lag_ticks`` (it writes each tick sorted by topic, so
its lag never changes the recording) and has written every tick before the run stops. A service whose liveliness token disappears
(crash, ``kill -9``: reported by Zenoh within about 0.5 s) aborts the run at once, naming the
service; every service then stops and the logger finishes its MCAP as 'aborted'.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from tqdm import tqdm

from thermalsim.protocols import ProtocolError, RunControl, ServiceDone, ServiceReady, Tick, Topics, decode, encode
from thermalsim.protocols.messages import PROTOCOL_VERSION, ErrorReport
from thermalsim.runtime.bus import ZenohBus
from thermalsim.runtime.plan import COORDINATOR, service_names
from thermalsim.scenario import TICK_S, Scenario

log = logging.getLogger("thermalsim.coordinator")


class RunAborted(RuntimeError):
    pass


@dataclass
class CoordinatorResult:
    status: str
    reason: str
    ticks_done: int
    wall_s: float


class Coordinator:
    def __init__(self, sc: Scenario, run_id: str, bus: ZenohBus, *, ready_timeout_s: float = 90.0,
                 tick_timeout_s: float = 600.0, progress: bool = True, logger_lag_ticks: int = 40):
        self.sc = sc
        self.topics = Topics(run_id)
        self.bus = bus
        self.planned = service_names(sc)
        self.ready_timeout_s = ready_timeout_s
        self.tick_timeout_s = tick_timeout_s
        self.progress = progress
        self.alive: set[str] = set()
        self.logger_lag_ticks = logger_lag_ticks
        self.logger_done = -1

    def _publish(self, suffix: str, msg: object) -> None:
        self.bus.publish(self.topics.key(suffix), encode(msg))

    def _control(self, tick: int, kind: str, reason: str) -> None:
        self._publish("clock/control", RunControl(run_id=self.topics.run_id, tick=tick, sim_time_s=tick * TICK_S,
                                                  source=COORDINATOR, kind=kind, reason=reason))

    def _events(self, timeout_s: float):
        ev = self.bus.recv(timeout_s)
        if ev is None:
            return None
        name = ev.key.rsplit("/", 1)[1] if ev.kind in ("alive", "dead") else None
        if ev.kind == "alive":
            self.alive.add(name)
            return None
        if ev.kind == "dead":
            self.alive.discard(name)
            if name in self.planned:
                raise RunAborted(f"service '{name}' died (its liveliness token disappeared)")
            return None
        suffix = self.topics.suffix(ev.key)
        try:
            if suffix.endswith("/ready"):
                return suffix, decode(ev.payload, ServiceReady)
            if suffix.endswith("/done"):
                return suffix, decode(ev.payload, ServiceDone)
            if suffix.endswith("/error"):
                rep = decode(ev.payload, ErrorReport)
                log.warning("service %s rejected a message on %s at tick %d: %s", rep.source, rep.topic, rep.tick,
                            rep.reason)
        except ProtocolError as exc:
            log.warning("coordinator rejected a message on %s: %s", suffix, exc)
        return None

    def wait_ready(self) -> None:
        ready: set[str] = set()
        deadline = time.monotonic() + self.ready_timeout_s
        while ready != set(self.planned):
            if time.monotonic() > deadline:
                raise RunAborted(f"services not ready after {self.ready_timeout_s:.0f} s: "
                                 f"{sorted(set(self.planned) - ready)}")
            got = self._events(0.2)
            if got and isinstance(got[1], ServiceReady):
                msg = got[1]
                if msg.protocol_version != PROTOCOL_VERSION:
                    raise RunAborted(f"service '{msg.source}' speaks protocol {msg.protocol_version}, "
                                     f"the coordinator {PROTOCOL_VERSION}")
                ready.add(msg.source)
        log.info("all %d services ready", len(ready))

    def run(self) -> CoordinatorResult:
        t = self.topics
        for key in ("svc/*/ready", "svc/*/done", "svc/*/error"):
            self.bus.subscribe(t.key(key))
        self.bus.watch_liveliness(t.alive_all)
        self.bus.declare_alive(t.alive(COORDINATOR))
        t0 = time.monotonic()
        k = 0
        try:
            self.wait_ready()
            self._control(0, "start", "all services ready")
            n = self.sc.n_ticks
            bar = tqdm(total=n, desc=f"{self.sc.name}", unit="tick", disable=not self.progress, mininterval=0.5)
            sim_services = [s for s in self.planned if s != "logger"]
            for k in range(n):
                self._publish("clock/tick", Tick(run_id=t.run_id, tick=k, sim_time_s=k * TICK_S, source=COORDINATOR,
                                                 n_ticks=n))
                done: set[str] = set()
                deadline = time.monotonic() + self.tick_timeout_s
                while len(done) < len(sim_services) or self.logger_done < k - self.logger_lag_ticks:
                    got = self._events(0.1)
                    if got and isinstance(got[1], ServiceDone):
                        msg = got[1]
                        if msg.source == "logger":
                            self.logger_done = max(self.logger_done, msg.tick)
                        elif msg.tick == k:
                            done.add(msg.source)
                    if time.monotonic() > deadline:
                        raise RunAborted(f"tick {k}: no 'done' after {self.tick_timeout_s:.0f} s from "
                                         f"{sorted(set(sim_services) - done) or ['logger']}")
                bar.update(1)
            bar.close()
            deadline = time.monotonic() + self.tick_timeout_s
            while self.logger_done < n - 1:            # the recording is complete before 'stop'
                got = self._events(0.1)
                if got and isinstance(got[1], ServiceDone) and got[1].source == "logger":
                    self.logger_done = max(self.logger_done, got[1].tick)
                if time.monotonic() > deadline:
                    raise RunAborted(f"logger has written only {self.logger_done + 1} of {n} ticks")
            self._control(n, "stop", "all ticks done")
            self._wait_exit(30.0)
            return CoordinatorResult("complete", "", n, time.monotonic() - t0)
        except RunAborted as exc:
            log.error("run aborted at tick %d: %s", k, exc)
            self._control(k, "abort", str(exc))
            self._wait_exit(15.0)
            return CoordinatorResult("aborted", str(exc), k, time.monotonic() - t0)
        except KeyboardInterrupt as exc:
            self._control(k, "abort", f"interrupted ({exc})")
            self._wait_exit(10.0)
            raise
        except BaseException as exc:
            self._control(k, "abort", f"coordinator stopped: {type(exc).__name__} {exc}")
            self._wait_exit(10.0)
            raise

    def _wait_exit(self, timeout_s: float) -> None:
        """Give the services time to finish (the logger closes its MCAP) before the router goes."""
        deadline = time.monotonic() + timeout_s
        while (self.alive & set(self.planned)) and time.monotonic() < deadline:
            try:
                self._events(0.1)
            except RunAborted:
                pass
