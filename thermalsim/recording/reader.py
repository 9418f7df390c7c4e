"""Read ThermalSim MCAP recordings (the analyser's only input).

``iter_messages`` uses the indexed reader when the file has a summary and falls back to the
stream reader otherwise, so the file of a crashed logger (no footer; the open chunk is lost)
still yields every closed chunk. ``load_run`` turns a recording into ``RunData`` arrays.
"""
from __future__ import annotations

import json
import logging
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Metadata, Schema

from thermalsim.physics.comfort import ComfortBand
from thermalsim.protocols.codec import decode, message_types
from thermalsim.recording.rundata import RunData

log = logging.getLogger(__name__)


class RecordingError(ValueError):
    """A file is not a readable ThermalSim recording; the message names the file and says why."""


#: the 8 bytes every MCAP file starts with (MCAP specification, "Magic")
MCAP_MAGIC = b"\x89MCAP0\r\n"


def _check_file(p: Path) -> None:
    if not p.exists():
        raise RecordingError(f"{p}: no such recording")
    if p.is_dir():
        raise RecordingError(f"{p}: is a folder, not an MCAP recording")
    try:
        with open(p, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise RecordingError(f"{p}: empty file (0 bytes), not an MCAP recording")
    if head != MCAP_MAGIC[: len(head)] or len(head) < len(MCAP_MAGIC):
        raise RecordingError(f"{p}: not an MCAP recording (the file does not start with the MCAP magic bytes)")


def recording_is_complete(meta: dict[str, dict[str, str]], finished: bool) -> bool:
    """True if the writer finished the file and the run's status record says 'complete'."""
    return finished and meta.get("run_status", {}).get("status") == "complete"


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    schema: str
    log_time_ns: int
    sequence: int
    data: bytes


def _iter_stream(path: Path) -> Iterator[Any]:
    with open(path, "rb") as fh:
        reader = StreamReader(fh, skip_magic=False)
        try:
            for record in reader.records:
                yield record
        except Exception as exc:  # truncated tail of a crashed writer
            log.warning("%s: recording ends early (%s); using everything before it", path, exc)


def read_recording(path: str | Path) -> tuple[list[RecordedMessage], dict[str, dict[str, str]], bool]:
    """(messages in file order, metadata by name, file_was_finished)."""
    p = Path(path)
    _check_file(p)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    out: list[RecordedMessage] = []
    meta: dict[str, dict[str, str]] = {}
    finished = False
    try:
        with open(p, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            finished = summary is not None
            if finished:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    out.append(RecordedMessage(channel.topic, schema.name if schema else "", message.log_time,
                                               message.sequence, message.data))
                for m in reader.iter_metadata():
                    meta[m.name] = dict(m.metadata)
                return out, meta, True
    except Exception as exc:
        log.warning("%s: indexed read failed (%s); falling back to the stream reader", p, exc)
        out, meta = [], {}
    for record in _iter_stream(p):
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = (record.topic, record.schema_id)
        elif isinstance(record, Message):
            topic, sid = channels[record.channel_id]
            out.append(RecordedMessage(topic, schemas.get(sid, ""), record.log_time, record.sequence, record.data))
        elif isinstance(record, Metadata):
            meta[record.name] = dict(record.metadata)
    return out, meta, False


def decoded_messages(path: str | Path) -> Iterator[tuple[str, Any]]:
    types = message_types()
    messages, _meta, _ = read_recording(path)
    for m in messages:
        cls = types.get(m.schema)
        if cls is None:
            continue
        yield m.topic, decode(m.data, cls)


def _typed_metadata(run_meta: dict[str, str], scenario_doc: dict[str, Any]) -> dict[str, Any]:
    """MCAP metadata is str -> str; parse the known fields once, here at the edge."""
    out: dict[str, Any] = dict(run_meta)
    for key in ("seed", "n_ticks", "tick_s", "warmup_days"):
        if key in out:
            out[key] = int(out[key])
    for key in ("t_low_c", "t_high_c"):
        if key in out:
            out[key] = float(out[key])
    for key in ("room_ids", "services", "versions"):
        if key in out:
            out[key] = json.loads(out[key])
    if "spot_enabled" in out:
        out["spot_enabled"] = out["spot_enabled"] == "true"
    out["scenario"] = scenario_doc
    return out


def load_run(path: str | Path) -> RunData:
    """Build the analyser's arrays from a recording (see RunData for shapes and meaning)."""
    messages, meta, finished = read_recording(path)
    run_meta = meta.get("run", {})
    if not run_meta:
        raise RecordingError(f"{path}: no 'run' metadata record; not a ThermalSim recording")
    try:
        scenario_doc = tomllib.loads(run_meta.get("scenario_toml", ""))
        room_ids = tuple(json.loads(run_meta["room_ids"]))
        n_ticks = int(run_meta["n_ticks"])
        tick_s = int(run_meta["tick_s"])
        float(run_meta["t_low_c"]), float(run_meta["t_high_c"]), run_meta["season"], run_meta["run_id"]
    except (KeyError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise RecordingError(f"{path}: malformed 'run' metadata record ({type(exc).__name__}: {exc})") from None
    nr = len(room_ids)
    types = message_types()

    def arr(shape: tuple[int, ...], fill: float = np.nan) -> np.ndarray:
        return np.full(shape, fill, dtype=float)

    t_oc, t_un = arr((n_ticks, nr)), arr((n_ticks, nr))
    occ = np.zeros((n_ticks, nr), dtype=np.uint8)
    fan, heat = np.zeros((n_ticks, nr)), np.zeros((n_ticks, nr))
    t_out, power, heating, cooling, fan_kw, spot_kw = (arr((n_ticks,)) for _ in range(6))
    supply, recirc = arr((n_ticks,)), arr((n_ticks,))
    flows = arr((n_ticks, nr))
    predicted: dict[int, np.ndarray] = {}
    predicted_30s = np.zeros((n_ticks, nr), dtype=np.uint8)
    have_plan = False
    status: list[tuple[int, str, float]] = []
    errors: list[tuple[int, str, str]] = []
    pacing: dict[str, float] | None = None
    last_tick = -1
    room_index = {r: i for i, r in enumerate(room_ids)}
    for m in messages:
        cls = types.get(m.schema)
        if cls is None:
            continue
        msg: Any = decode(m.data, cls)
        k = msg.tick
        if k >= n_ticks:
            continue
        suffix = m.topic.split("/", 2)[2] if m.topic.count("/") >= 2 else m.topic
        if m.schema == "thermalsim.RoomStates":
            t_oc[k], t_un[k] = msg.t_oc_c, msg.t_un_c
        elif m.schema == "thermalsim.OccupancyActual":
            occ[k] = msg.occupied
        elif m.schema == "thermalsim.SpotCommand":
            i = room_index[msg.room_id]
            fan[k, i], heat[k, i] = msg.fan_speed_m_s, msg.heater_duty
        elif m.schema == "thermalsim.AhuState":
            t_out[k], power[k] = msg.t_out_c, msg.power_kw
            heating[k], cooling[k], fan_kw[k], spot_kw[k] = msg.heating_kw, msg.cooling_kw, msg.fan_kw, msg.spot_heater_kw
            supply[k], recirc[k], flows[k] = msg.supply_temp_c, msg.recirc_fraction, msg.room_flow_m3_s
            last_tick = max(last_tick, k)
        elif m.schema == "thermalsim.OccupancyDayPlan":
            rows = np.array(msg.predicted, dtype=np.uint8).T          # (2880, rooms)
            end = min(k + rows.shape[0], n_ticks)
            predicted_30s[k:end] = rows[: end - k]
            have_plan = True
        elif m.schema == "thermalsim.OccupancyForecast":
            predicted[k] = np.array(msg.occupied, dtype=np.uint8)
        elif m.schema == "thermalsim.AhuCommand":
            status.append((k, msg.status, msg.comfort_slack_k))
        elif m.schema == "thermalsim.ErrorReport":
            errors.append((k, msg.topic, msg.reason))
        elif m.schema == "thermalsim.PacingReport":
            pacing = {"speed": msg.speed, "ticks_done": float(msg.ticks_done), "late_ticks": float(msg.late_ticks),
                      "max_late_s": msg.max_late_s, "behind_s": msg.behind_s, "final": float(msg.final)}
    complete = recording_is_complete(meta, finished) and last_tick == n_ticks - 1
    n_valid = last_tick + 1
    if n_valid < n_ticks:
        log.warning("%s: recording has %d of %d ticks; analysing the complete ones", path, n_valid, n_ticks)
    sl = slice(0, max(n_valid, 0))
    season = run_meta["season"]
    band = ComfortBand(float(run_meta["t_low_c"]), float(run_meta["t_high_c"]))
    return RunData(
        run_id=run_meta["run_id"], metadata=_typed_metadata(run_meta, scenario_doc), tick_s=tick_s,
        room_ids=room_ids, start_date=run_meta["start_date"], season=season,
        pmv_low=np.full(nr, band.pmv_low), pmv_high=np.full(nr, band.pmv_high),
        t_low_c=np.full(nr, band.t_low_c), t_high_c=np.full(nr, band.t_high_c),
        sim_time_s=np.arange(n_valid, dtype=np.int64) * tick_s,
        t_oc_c=t_oc[sl], t_un_c=t_un[sl], occupied=occ[sl], fan_speed_m_s=fan[sl], heater_duty=heat[sl],
        t_out_c=t_out[sl], power_kw=power[sl], heating_kw=heating[sl], cooling_kw=cooling[sl], fan_kw=fan_kw[sl],
        spot_heater_kw=spot_kw[sl], supply_temp_c=supply[sl], recirc_fraction=recirc[sl], room_flow_m3_s=flows[sl],
        predicted_occupancy=predicted, controller_status=status, errors=errors, complete=complete, pacing=pacing,
        predicted_occupied=predicted_30s[sl] if have_plan else None,
    )
