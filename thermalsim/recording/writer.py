"""MCAP writer for ThermalSim runs.

Messages are written with their msgpack bytes exactly as they crossed the bus (message
encoding ``msgpack``) under a JSON Schema record per message type (schema encoding
``jsonschema``). ``log_time`` and ``publish_time`` are simulated time in ns since the run start
(not wall clock) so recordings are deterministic. Chunks are closed every ``flush_every_ticks``
simulated ticks (deterministic), so a crash loses at most that much. The file is written as
``<name>.mcap.partial`` and renamed to ``<name>.mcap`` only when the run completed; an aborted
run is finished and renamed ``<name>.aborted.mcap`` - a half-written result never looks complete.
A write that fails (disk full, folder gone) raises ``OutputError`` naming the file; the file is
then left as ``.partial`` (the stream reader recovers what reached the disk).
"""
from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Any, Iterable

import zlib

import mcap
import zstandard
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from thermalsim.outputs import ensure_dir, output_error
from thermalsim.protocols.codec import json_schema

NS_PER_S = 1_000_000_000
_MESSAGE_INDEX_OPCODE = 0x07
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")   # MCAP Message record: opcode 0x05, length, channel, sequence, times
_MESSAGE_HEAD = struct.Struct("<BQHI")       # the same record's opcode, length, channel and sequence ...
_MESSAGE_TIMES = struct.Struct("<QQ")        # ... and its log and publish times, which follow them
_MESSAGE_OPCODE = 0x05


class _PackedMessageIndex(MessageIndex):
    """A chunk's message index written with one ``struct`` call: the same bytes as
    ``MessageIndex.write`` (opcode, length, channel id, entries' byte length, then each
    (log_time, offset) as two little-endian uint64), which calls ``write8`` twice per entry."""

    def write(self, stream: Any) -> None:
        entries = self.records
        n = len(entries)
        flat = [value for entry in entries for value in entry]
        stream.write(struct.pack(f"<BQHI{2 * n}Q", _MESSAGE_INDEX_OPCODE, 6 + 16 * n, self.channel_id, 16 * n, *flat))


#: mcap versions whose private ``Writer.__finalize_chunk`` ``_OneCompressorWriter`` repeats
#: (tests/test_cli_and_recording.py holds its files equal to the library writer's, byte for byte)
_FINALIZE_CHUNK_OF = frozenset({"1.6.0"})
#: ``zstandard.compress``'s level, which the mcap writer uses: part of the recorded bytes
_ZSTD_LEVEL = 3


class _OneCompressorWriter(Writer):
    """mcap's ``Writer`` with one zstd compressor for every chunk of the file.

    The library compresses each chunk with ``zstandard.compress(data)``, which builds a new
    ``ZstdCompressor(level=3)`` (and clears its tables) per call; one compressor reused gives
    the same bytes (zstandard documents the two as equivalent) at about half the CPU per
    chunk. This is ``Writer.__finalize_chunk`` of the mcap versions in ``_FINALIZE_CHUNK_OF``
    with only that call changed; other versions use the library writer as it is."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._zstd = zstandard.ZstdCompressor(level=_ZSTD_LEVEL)

    def _Writer__finalize_chunk(self) -> None:
        builder = self._Writer__chunk_builder               # type: ignore[attr-defined]
        if not builder or builder.num_messages == 0:
            return
        if self._Writer__compression != CompressionType.ZSTD:   # type: ignore[attr-defined]
            Writer._Writer__finalize_chunk(self)             # type: ignore[attr-defined]
            return
        self._Writer__statistics.chunk_count += 1            # type: ignore[attr-defined]
        chunk_data = builder.end()
        compressed_data: bytes = self._zstd.compress(chunk_data)
        chunk = Chunk(compression="zstd", data=compressed_data, message_start_time=builder.message_start_time,
                      message_end_time=builder.message_end_time,
                      uncompressed_crc=zlib.crc32(chunk_data) if self._Writer__enable_crcs else 0,  # type: ignore
                      uncompressed_size=len(chunk_data))
        record_builder = self._Writer__record_builder        # type: ignore[attr-defined]
        stream = self._Writer__stream                        # type: ignore[attr-defined]
        self._Writer__flush()                                # type: ignore[attr-defined]
        chunk_start_offset = stream.tell()
        chunk.write(record_builder)
        chunk_index = ChunkIndex(message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                                 chunk_start_offset=chunk_start_offset, chunk_length=record_builder.count,
                                 message_index_offsets={}, message_index_length=0, compression=chunk.compression,
                                 compressed_size=len(compressed_data), uncompressed_size=chunk.uncompressed_size)
        self._Writer__flush()                                # type: ignore[attr-defined]
        message_index_start_offset = stream.tell()
        if self._Writer__index_types & IndexType.MESSAGE:    # type: ignore[attr-defined]
            for cid, index in builder.message_indices.items():
                chunk_index.message_index_offsets[cid] = message_index_start_offset + record_builder.count
                index.write(record_builder)
        chunk_index.message_index_length = record_builder.count
        self._Writer__flush()                                # type: ignore[attr-defined]
        self._Writer__chunk_indices.append(chunk_index)      # type: ignore[attr-defined]
        builder.reset()


def mcap_writer(stream: Any, **kwargs: Any) -> Writer:
    """The mcap writer ThermalSim records with: ``_OneCompressorWriter`` where this mcap
    version's chunk code is the one it repeats, else the library's ``Writer``."""
    cls = _OneCompressorWriter if getattr(mcap, "__version__", "") in _FINALIZE_CHUNK_OF else Writer
    return cls(stream, **kwargs)


class McapRecorder:
    def __init__(self, final_path: str | Path, *, library: str, flush_every_ticks: int = 20):
        self.final_path = Path(final_path)
        ensure_dir(self.final_path.parent)
        self.partial_path = self.final_path.with_name(self.final_path.name + ".partial")
        try:
            self._fh = open(self.partial_path, "wb")
            self._writer = mcap_writer(self._fh, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
            self._writer.start(profile="", library=library)
        except OSError as exc:
            raise output_error(self.partial_path, exc) from None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        #: per channel id, [channel id, next sequence number]; per topic prefix, the same lists by
        #: the rest of the topic (``write_many``'s one lookup per record)
        self._slots: dict[int, list[int]] = {}
        self._by_prefix: dict[str, dict[str, list[int]]] = {}
        self.flush_every_ticks = flush_every_ticks
        self._last_flush_tick = 0
        self.n_messages = 0
        self._finished = False

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        try:
            self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})
        except OSError as exc:
            raise output_error(self.partial_path, exc) from None

    def _channel(self, topic: str, msg_type: Any) -> int:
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
        self._slots[cid] = [cid, 0]
        return cid

    def write(self, topic: str, msg_type: Any, payload: bytes, sim_time_s: float) -> None:
        try:
            self._write(topic, msg_type, payload, sim_time_s)
        except OSError as exc:
            raise output_error(self.partial_path, exc) from None

    def _write(self, topic: str, msg_type: Any, payload: bytes, sim_time_s: float) -> None:
        cid = self._channel(topic, msg_type)
        slot = self._slots[cid]
        seq = slot[1]
        slot[1] = seq + 1
        t_ns = int(round(sim_time_s * NS_PER_S))
        self._writer.add_message(channel_id=cid, log_time=t_ns, data=payload, publish_time=t_ns, sequence=seq)
        self.n_messages += 1

    def write_many(self, records: Iterable[tuple[str, Any, bytes, float]], *, prefix: str = "") -> None:
        """Write several messages (e.g. one tick's) - the same bytes as ``write`` one by one.

        Each record is (topic, message type, payload, sim_time_s); its channel's topic is
        ``prefix + topic`` (the logger passes the run's key prefix and the topic suffixes).
        The mcap writer serialises each message through several Python calls; here the
        records go straight into the open chunk with one ``struct`` call each, updating the
        chunk's message index and the file statistics exactly as ``Writer.add_message``
        does (tests/test_cli_and_recording.py compares the two byte for byte). Falls back to
        ``write`` if this mcap version's writer is laid out differently.
        """
        try:
            self._write_many(records, prefix)
        except OSError as exc:
            raise output_error(self.partial_path, exc) from None

    def _write_many(self, records: Iterable[tuple[str, Any, bytes, float]], prefix: str) -> None:
        w = self._writer
        chunk = getattr(w, "_Writer__chunk_builder", None)
        stats = getattr(w, "_Writer__statistics", None)
        finalize = getattr(w, "_Writer__maybe_finalize_chunk", None)
        chunk_size = getattr(w, "_Writer__chunk_size", None)
        buf = getattr(getattr(chunk, "record_writer", None), "_buffer", None)
        if chunk is None or stats is None or finalize is None or buf is None or chunk_size is None \
                or not hasattr(chunk, "message_indices"):
            for topic, msg_type, payload, sim_time_s in records:
                self._write(prefix + topic, msg_type, payload, sim_time_s)
            return
        pack = _MESSAGE_HEAD.pack                # the times' 16 bytes packed once per time stamp
        slots = self._by_prefix.get(prefix)
        if slots is None:
            slots = self._by_prefix[prefix] = {}
        indices = chunk.message_indices          # cleared by a chunk's reset(), never replaced
        out = chunk.record_writer._buffer        # replaced when a chunk ends: re-read after one may have
        pos = out.tell()
        # the records' bytes, written to the chunk in one call at the end or before the chunk
        # may end (``flush``); the file statistics' per-channel counts are the slots' sequence
        # numbers, set in ``finish`` (``_sync_channel_counts``)
        parts: list[bytes] = []
        last_s: float | None = None
        t_ns = 0
        times = b""
        # the batch's time span and count go into the file statistics and the chunk once, at the
        # end or before anything that may end the chunk (``flush``), as add_message would leave them
        n = written = 0
        lo = hi = 0

        def flush() -> None:
            if parts:
                out.write(b"".join(parts))
                parts.clear()
            if not n:
                return
            if stats.message_count == 0 or lo < stats.message_start_time:
                stats.message_start_time = lo
            if hi > stats.message_end_time:
                stats.message_end_time = hi
            stats.message_count += n
            if chunk.num_messages == 0 or lo < chunk.message_start_time:
                chunk.message_start_time = lo
            if hi > chunk.message_end_time:
                chunk.message_end_time = hi
            chunk.num_messages += n

        for topic, msg_type, payload, sim_time_s in records:
            try:
                slot = slots[topic]
            except KeyError:
                flush()
                n = 0
                slot = slots[topic] = self._slots[self._channel(prefix + topic, msg_type)]
                out = chunk.record_writer._buffer    # registering may have ended the chunk
                pos = out.tell()
            cid, seq = slot
            slot[1] = seq + 1
            if sim_time_s != last_s:             # a tick's messages share their time stamp
                last_s = sim_time_s
                t_ns = int(round(sim_time_s * NS_PER_S))
                times = _MESSAGE_TIMES.pack(t_ns, t_ns)
            if not n:
                lo = hi = t_ns
            elif t_ns < lo:
                lo = t_ns
            elif t_ns > hi:
                hi = t_ns
            n += 1
            written += 1
            try:
                indices[cid].records.append((t_ns, pos))
            except KeyError:
                indices[cid] = _PackedMessageIndex(channel_id=cid, records=[(t_ns, pos)])
            parts.append(pack(_MESSAGE_OPCODE, 22 + len(payload), cid, seq))
            parts.append(times)
            parts.append(payload)
            pos += 31 + len(payload)             # the record: 9-byte opcode and length, 22 + payload
            if pos > chunk_size:
                flush()
                n = 0
                finalize()
                out = chunk.record_writer._buffer
                pos = out.tell()
        flush()
        self.n_messages += written

    def _sync_channel_counts(self) -> None:
        """The file statistics' message count per channel: the messages written on it, which is
        its slot's next sequence number (``write`` and ``write_many`` both advance it)."""
        stats = getattr(self._writer, "_Writer__statistics", None)
        if stats is not None:
            counts = stats.channel_message_counts
            for cid, seq in self._slots.values():
                counts[cid] = seq

    def tick_done(self, tick: int) -> None:
        if tick - self._last_flush_tick >= self.flush_every_ticks:
            try:
                self._writer.flush()
            except OSError as exc:
                raise output_error(self.partial_path, exc) from None
            self._last_flush_tick = tick

    def finish(self, status: str, reason: str = "") -> Path:
        """Write the run-status metadata, the summary, and move the file to its final name.
        If that fails (``OutputError``), the file stays ``.partial``: never complete-looking."""
        if self._finished:
            return self.final_path
        self._finished = True
        try:
            self._writer.add_metadata("run_status", {"status": status, "reason": reason,
                                                     "messages": str(self.n_messages)})
            self._sync_channel_counts()
            self._writer.finish()
            self._fh.close()
            target = self.final_path if status == "complete" else self.final_path.with_suffix(f".{status}.mcap")
            os.replace(self.partial_path, target)
        except OSError as exc:
            self._abandon()
            raise output_error(self.partial_path, exc) from None
        return target

    def _abandon(self) -> None:
        """Close the file without finishing it (it stays ``.partial``)."""
        try:
            self._fh.close()
        except OSError:
            pass
