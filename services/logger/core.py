"""Logger core: records every message of the run to MCAP in a deterministic order.

Tick k is written when the coordinator's tick-k message and every service's
``svc/<name>/done`` for tick k have arrived *and* the number of tick-k messages received from
each service equals the count it declared in its done message. Within a tick, messages are
written sorted by topic, so the file does not depend on arrival order (same scenario + seed =>
same bytes, in one process or many). Rejected (malformed) messages are recorded as
ErrorReports on ``svc/logger/error``.
"""
from __future__ import annotations

import json
import logging
import platform
from collections import defaultdict
from importlib import metadata as im
from pathlib import Path
from typing import Any

from thermalsim.protocols import ErrorReport
from thermalsim.protocols.messages import PROTOCOL_VERSION
from thermalsim.recording.writer import McapRecorder
from thermalsim.runtime.core import ServiceCore
from thermalsim.scenario import TICK_S, Scenario

log = logging.getLogger(__name__)


def software_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "protocol": PROTOCOL_VERSION}
    for dist in ("thermalsim", "eclipse-zenoh", "mcap", "msgpack", "numpy", "scipy", "pyomo", "highspy"):
        try:
            out[dist] = im.version(dist)
        except im.PackageNotFoundError:
            out[dist] = "not installed"
    return out


class LoggerCore(ServiceCore):
    name = "logger"
    role = "logger"
    subscriptions = ("**",)

    def __init__(self, scenario: Scenario, run_id: str, out_path: str | Path, services: list[str]):
        super().__init__()
        self.sc = scenario
        self.run_id = run_id
        self.services = [s for s in services if s != self.name]
        self.recorder = McapRecorder(out_path, library=f"thermalsim {software_versions()['thermalsim']}")
        band = scenario.comfort_band
        self.recorder.add_metadata("run", {
            "run_id": run_id, "scenario_name": scenario.name, "scenario_toml": scenario.text,
            "seed": str(scenario.seed), "season": scenario.season, "start_date": scenario.sim_start.date().isoformat(),
            "n_ticks": str(scenario.n_ticks), "tick_s": str(TICK_S), "room_ids": json.dumps(list(scenario.rooms)),
            "t_low_c": repr(band.t_low_c), "t_high_c": repr(band.t_high_c), "controller": scenario.controller,
            "spot_enabled": str(scenario.spot_enabled).lower(), "plant_model": scenario.plant_model,
            "services": json.dumps(sorted(self.services)), "versions": json.dumps(software_versions(), sort_keys=True),
            "warmup_days": str(scenario.warmup_days),
        })
        self.pending: dict[int, list[tuple[str, type, bytes, int]]] = defaultdict(list)
        self.counts: dict[tuple[str, int], int] = defaultdict(int)
        self.declared: dict[int, dict[str, int]] = defaultdict(dict)
        self.ticks_seen: set[int] = set()
        self.written_through = -1
        self.current_tick = 0

    # The logger keeps raw bytes, so the shell hands it (suffix, msg, raw).
    def accept_raw(self, suffix: str, msg: Any, raw: bytes) -> None:
        if getattr(msg, "source", None) == self.name:
            return  # our own done messages come back through the '**' subscription
        k = int(msg.tick)
        if k <= self.written_through:
            log.warning("late message on %s for tick %d (already written); recording it at tick %d",
                        suffix, k, self.written_through + 1)
            k = self.written_through + 1
        name = type(msg).SCHEMA_NAME
        if name == "thermalsim.Tick":
            self.ticks_seen.add(k)
        elif name == "thermalsim.ServiceDone":
            self.declared[k][msg.source] = msg.n_published
        elif name in ("thermalsim.RunControl", "thermalsim.ServiceReady"):
            return  # lifecycle/handshake: recorded as run_status metadata at finish
        else:
            self.counts[(msg.source, k)] += 1
        self.pending[k].append((suffix, type(msg), raw, msg.sim_time_s))

    def record_rejected(self, suffix: str, reason: str) -> None:
        """A message that failed validation: keep a trace in the recording."""
        from thermalsim.protocols import encode
        k = self.written_through + 1
        rep = ErrorReport(run_id=self.run_id, tick=k, sim_time_s=k * TICK_S, source=self.name,
                          topic=suffix, reason=reason[:1000])
        self.pending[k].append(("svc/logger/error", ErrorReport, encode(rep), k * TICK_S))

    def ready(self, tick: int) -> bool:
        if tick not in self.ticks_seen:
            return False
        declared = self.declared.get(tick, {})
        for s in self.services:
            if s not in declared or self.counts.get((s, tick), 0) < declared[s]:
                return False
        return True

    def waiting_for(self, tick: int) -> list[str]:
        declared = self.declared.get(tick, {})
        out = [] if tick in self.ticks_seen else ["coordinator tick"]
        for s in self.services:
            if s not in declared:
                out.append(f"{s} done")
            elif self.counts.get((s, tick), 0) < declared[s]:
                out.append(f"{s} messages {self.counts.get((s, tick), 0)}/{declared[s]}")
        return out

    def step(self, tick: int) -> list:
        batch = sorted(self.pending.pop(tick, []), key=lambda e: e[0])
        for suffix, cls, raw, t_s in batch:
            self.recorder.write(f"thermalsim/{self.run_id}/{suffix}", cls, raw, t_s)
        self.written_through = tick
        self.recorder.tick_done(tick)
        for key in [k for k in self.counts if k[1] <= tick]:
            del self.counts[key]
        self.declared.pop(tick, None)
        return []

    def finish_recording(self, status: str, reason: str = "") -> Path:
        # anything still pending (e.g. an aborted tick) is written so nothing is lost
        for k in sorted(self.pending):
            for suffix, cls, raw, t_s in sorted(self.pending[k], key=lambda e: e[0]):
                self.recorder.write(f"thermalsim/{self.run_id}/{suffix}", cls, raw, t_s)
        self.pending.clear()
        return self.recorder.finish(status, reason)
