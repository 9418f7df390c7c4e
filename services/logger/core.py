"""Logger core: records every message of the run to MCAP in a deterministic order.

The logger is a recorder (``records_all``): its inputs are every scheduled, recorded output
of every other service, taken from their declarations - so tick k is written as soon as
every message the declarations schedule for tick k is in, and no service has to announce
what it published. Event messages (error reports, diagnostics) are written with the tick
they are stamped with, or with the next tick still open if they arrive after it was written
(a service publishes them before its scheduled outputs of the tick, so in a clean run they
are always in time). Within a tick, messages are written sorted by topic, so the file does
not depend on arrival order (same scenario + seed => same bytes, in one process or many).
Rejected (malformed) messages are recorded as ErrorReports on ``svc/<logger>/error``. The
control plane (grants, progress, start-up) is not recorded.
"""
from __future__ import annotations

import functools
import json
import logging
import operator
import platform
from importlib import metadata as im
from pathlib import Path

from thermalsim.protocols.messages import PROTOCOL_VERSION
from thermalsim.runtime.core import Outbound, RecorderCore, ServiceContext, TickInputs
from thermalsim.runtime.declare import ServiceSpec, service_spec
from thermalsim.runtime.stepper import Record
from thermalsim.scenario import TICK_S

log = logging.getLogger(__name__)
_by_topic = operator.itemgetter(0)


def software_versions() -> dict[str, str]:
    """The versions recorded with a run: Python, the protocol and the main distributions."""
    return dict(_versions_read_once())


@functools.lru_cache(maxsize=1)
def _versions_read_once() -> tuple[tuple[str, str], ...]:
    # read from the installed metadata once per process (16 file reads per run otherwise): the
    # code a process runs is what it imported, so a later reinstall would not change it either
    out = {"python": platform.python_version(), "protocol": PROTOCOL_VERSION}
    for dist in ("thermalsim", "eclipse-zenoh", "mcap", "msgpack", "numpy", "scipy", "pyomo", "highspy"):
        try:
            out[dist] = im.version(dist)
        except im.PackageNotFoundError:
            out[dist] = "not installed"
    return tuple(out.items())


class LoggerCore(RecorderCore):
    """The run's recorder (see the module docstring)."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        return service_spec(ctx.name, "logger", records_all=True, description="records every message to MCAP")

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        super().__init__(ctx, spec)
        if ctx.out_path is None:
            raise ValueError(f"{ctx.name}: a recorder needs an output path (--out)")
        from thermalsim.recording.writer import McapRecorder    # imported to record, not to declare

        scenario = ctx.scenario
        self.sc = scenario
        self.root = f"thermalsim/{ctx.run_id}"
        self.prefix = f"{self.root}/"            # a record's key expression: prefix + topic suffix
        self.recorder = McapRecorder(ctx.out_path, library=f"thermalsim {software_versions()['thermalsim']}")
        band = scenario.comfort_band
        self.recorder.add_metadata("run", {
            "run_id": ctx.run_id, "scenario_name": scenario.name, "scenario_toml": scenario.text,
            "seed": str(scenario.seed), "season": scenario.season, "start_date": scenario.sim_start.date().isoformat(),
            "n_ticks": str(scenario.n_ticks), "tick_s": str(TICK_S), "room_ids": json.dumps(list(scenario.rooms)),
            "t_low_c": repr(band.t_low_c), "t_high_c": repr(band.t_high_c), "controller": scenario.controller,
            "spot_enabled": str(scenario.spot_enabled).lower(), "plant_model": scenario.plant_model,
            "services": json.dumps(sorted(n for n in ctx.services if n != ctx.name)),
            "versions": json.dumps(software_versions(), sort_keys=True),
            "warmup_days": str(scenario.warmup_days),
        })
        self.written_through = -1
        self.result_path: Path | None = None

    def write_records(self, records: list[Record]) -> None:
        """Write one tick's records, sorted by topic (a stable sort keeps each topic's order)."""
        self.recorder.write_many(sorted(records, key=_by_topic), prefix=self.prefix)

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        self.write_records(inputs.records)
        self.written_through = tick
        self.recorder.tick_done(tick)
        return []

    def finish(self, status: str, reason: str = "") -> None:
        self.result_path = self.recorder.finish(status, reason)
