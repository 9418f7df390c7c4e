"""Export a recording as a JSON-encoded MCAP that Foxglove / Lichtblick can open.

msgpack is a registered MCAP message encoding, but those viewers do not decode it; this
writes the same channels with ``message_encoding = "json"`` under the same JSON Schemas,
timestamps and metadata, plus an ``export`` metadata record (source file, whether the source
recording was complete). The copy is written to a temporary name and renamed when complete
(thermalsim/outputs.py): a failed export leaves no file that looks complete.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import msgpack
from mcap.writer import CompressionType, Writer

from thermalsim.outputs import atomic_path
from thermalsim.protocols.codec import json_schema, message_types
from thermalsim.recording.reader import RecordingError, read_recording, recording_is_complete


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote: the message count and whether the source recording was complete."""

    n_messages: int
    source_complete: bool


def export_json_mcap(src: str | Path, dst: str | Path, *, allow_incomplete: bool = False) -> ExportResult:
    """Write ``dst`` (JSON messages) from ``src`` (msgpack messages).

    Raises RecordingError if ``src`` is not a readable ThermalSim recording, or is incomplete
    (its writer never finished, or the run did not complete) and ``allow_incomplete`` is
    False; OutputError (naming ``dst``) if the copy cannot be written.
    """
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise RecordingError(f"{dst}: the output would overwrite the recording being exported")
    messages, meta, finished = read_recording(src)
    if "run" not in meta:
        raise RecordingError(f"{src}: no 'run' metadata record; not a ThermalSim recording")
    complete = recording_is_complete(meta, finished)
    if not complete and not allow_incomplete:
        raise RecordingError(
            f"{src}: incomplete recording (its writer did not finish or the run did not complete); pass "
            "--allow-incomplete to export the messages that can be read")
    types = message_types()
    n = 0
    with atomic_path(dst) as tmp:
        with open(tmp, "wb") as fh:
            w = Writer(fh, compression=CompressionType.ZSTD)
            w.start(profile="", library="thermalsim export-json")
            schemas: dict[str, int] = {}
            channels: dict[str, int] = {}
            for m in messages:
                cls = types.get(m.schema)
                if cls is None:
                    continue
                if m.topic not in channels:
                    if m.schema not in schemas:
                        schemas[m.schema] = w.register_schema(m.schema, "jsonschema",
                                                              json.dumps(json_schema(cls), sort_keys=True).encode())
                    channels[m.topic] = w.register_channel(m.topic, "json", schemas[m.schema])
                body = msgpack.unpackb(m.data, raw=False)
                w.add_message(channels[m.topic], log_time=m.log_time_ns, publish_time=m.log_time_ns,
                              data=json.dumps(body, separators=(",", ":")).encode(), sequence=m.sequence)
                n += 1
            for name, data in meta.items():
                w.add_metadata(name, data)
            w.add_metadata("export", {"source": str(src), "source_complete": "true" if complete else "false",
                                      "messages": str(n)})
            w.finish()
    return ExportResult(n, complete)
