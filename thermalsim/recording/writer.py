"""MCAP writer for ThermalSim runs.

Messages are written with their msgpack bytes exactly as they crossed the bus (message
encoding ``msgpack``) under a JSON Schema record per message type (schema encoding
``jsonschema``). ``log_time`` and ``publish_time`` are simulated time in ns since the run start
(not wall clock) so recordings are deterministic. Chunks are closed every ``flush_every_ticks``
simulated ticks (deterministic), so a crash loses at most that much. The file is written as
``<name>.mcap.partial`` and renamed to ``<name>.mcap`` only when the run completed; an aborted
run is finished and renamed ``<name>.aborted.mcap`` - a half-written result never looks complete.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from thermalsim.protocols.codec import json_schema

NS_PER_S = 1_000_000_000


class McapRecorder:
    def __init__(self, final_path: str | Path, *, library: str, flush_every_ticks: int = 20):
        self.final_path = Path(final_path)
        self.final_path.parent.mkdir(parents=True, exist_ok=True)
        self.partial_path = self.final_path.with_name(self.final_path.name + ".partial")
        self._fh = open(self.partial_path, "wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        self._writer.start(profile="", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.flush_every_ticks = flush_every_ticks
        self._last_flush_tick = 0
        self.n_messages = 0
        self._finished = False

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})

    def _channel(self, topic: str, msg_type: type) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        sname = msg_type.SCHEMA_NAME
        sid = self._schemas.get(sname)
        if sid is None:
            sid = self._writer.register_schema(
                name=sname, encoding="jsonschema",
                data=json.dumps(json_schema(msg_type), sort_keys=True).encode("utf-8"),
            )
            self._schemas[sname] = sid
        cid = self._writer.register_channel(topic=topic, message_encoding="msgpack", schema_id=sid, metadata={})
        self._channels[topic] = cid
        return cid

    def write(self, topic: str, msg_type: type, payload: bytes, sim_time_s: float) -> None:
        cid = self._channel(topic, msg_type)
        seq = self._seq.get(cid, 0)
        self._seq[cid] = seq + 1
        t_ns = int(round(sim_time_s * NS_PER_S))
        self._writer.add_message(channel_id=cid, log_time=t_ns, data=payload, publish_time=t_ns, sequence=seq)
        self.n_messages += 1

    def tick_done(self, tick: int) -> None:
        if tick - self._last_flush_tick >= self.flush_every_ticks:
            self._writer.flush()
            self._last_flush_tick = tick

    def finish(self, status: str, reason: str = "") -> Path:
        """Write the run-status metadata, the summary, and move the file to its final name."""
        if self._finished:
            return self.final_path
        self._finished = True
        self.add_metadata("run_status", {"status": status, "reason": reason, "messages": str(self.n_messages)})
        self._writer.finish()
        self._fh.close()
        target = self.final_path if status == "complete" else self.final_path.with_suffix(f".{status}.mcap")
        os.replace(self.partial_path, target)
        return target
