"""Export a recording as a JSON-encoded MCAP that Foxglove / Lichtblick can open.

msgpack is a registered MCAP message encoding, but those viewers do not decode it
(docs/architecture.md); this writes the same channels with ``message_encoding = "json"`` under the
same JSON Schemas, timestamps and metadata.
"""
from __future__ import annotations

import json
from pathlib import Path

import msgpack
from mcap.writer import CompressionType, Writer

from thermalsim.protocols.codec import json_schema, message_types
from thermalsim.recording.reader import read_recording


def export_json_mcap(src: str | Path, dst: str | Path) -> int:
    """Write ``dst`` (JSON messages) from ``src`` (msgpack messages); returns the message count."""
    messages, meta, _finished = read_recording(src)
    types = message_types()
    dst = Path(dst)
    tmp = dst.with_name(dst.name + ".partial")
    n = 0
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
        w.finish()
    tmp.replace(dst)
    return n
