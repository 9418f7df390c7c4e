"""Wire limits: each hostile input of issue 10's table is a ProtocolError naming the field,
rejected before element work; the declared maxima cover every valid message and are tight."""
from __future__ import annotations

import dataclasses
import time
import typing

import msgpack
import pytest
from wire_samples import PAPER_SHAPE, sample_message, samples_of_every_type

from thermalsim.protocols import (
    OccupancyDayPlan, ProtocolError, RoomStates, SpotCommand, WeatherActual, decode, encode, message_types,
)
from thermalsim.protocols.limits import (
    FIELD_DIMENSIONS, GENERIC, MAX_TICK, MAX_TIME_S, RunShape, limits_for, type_limits,
)

RUN = limits_for(PAPER_SHAPE)


def body_of(msg: typing.Any) -> dict[str, typing.Any]:
    return msgpack.unpackb(encode(msg), raw=False)


def rejects(payload: bytes, expected: type | None = None, limits=RUN) -> ProtocolError:
    with pytest.raises(ProtocolError) as ei:
        decode(payload, expected, limits=limits)
    assert len(str(ei.value)) < 600
    return ei.value


# -- the declared maxima -------------------------------------------------------------------------

def test_every_list_field_of_every_type_declares_its_dimensions() -> None:
    for name, cls in message_types().items():
        hints = typing.get_type_hints(cls)
        lists = {f.name for f in dataclasses.fields(cls) if typing.get_origin(hints[f.name]) is tuple}
        declared = set(FIELD_DIMENSIONS.get(name, {}))
        assert declared == lists, f"{name}: FIELD_DIMENSIONS lists {sorted(declared)}, the type has {sorted(lists)}"
    assert set(FIELD_DIMENSIONS) <= set(message_types()), "FIELD_DIMENSIONS names a type that does not exist"


@pytest.mark.parametrize("shape", [PAPER_SHAPE, RunShape(n_rooms=1, horizon_steps=6, n_ticks=10),
                                   RunShape(n_rooms=40, horizon_steps=288, n_ticks=2880 * 25, max_str_bytes=256)])
def test_declared_maximum_covers_the_widest_message_and_is_tight(shape: RunShape) -> None:
    limits = limits_for(shape)
    for name, cls in message_types().items():
        widest = encode(sample_message(cls, shape, widest=True))
        cap = limits.for_type(name).max_payload_bytes
        assert len(widest) <= cap, name
        # the slack is only the widest-form headers (5 bytes each) where shorter forms were used
        assert cap <= 1.02 * len(widest) + 256, f"{name}: bound {cap} vs {len(widest)}"
        decode(widest, cls, limits=limits)       # the widest valid message is accepted


def test_every_type_round_trips_under_run_limits() -> None:
    for name, msg in samples_of_every_type().items():
        raw = encode(msg, limits=RUN)
        assert decode(raw, type(msg), limits=RUN) == msg
        assert decode(raw) == msg


def test_a_type_missing_from_the_dimension_table_is_named() -> None:
    @dataclasses.dataclass(frozen=True)
    class Unlisted:
        SCHEMA_NAME = "test.Unlisted"
        SCHEMA_VERSION = 1
        values: tuple[float, ...] = dataclasses.field(metadata={})

    with pytest.raises(KeyError, match="test.Unlisted.values"):
        type_limits(Unlisted, PAPER_SHAPE)


# -- the rows of the table ---------------------------------------------------------------

def test_a_14_mb_day_plan_is_rejected_by_its_size_before_any_element_is_read() -> None:
    plan = sample_message(OccupancyDayPlan)
    body = body_of(plan)
    body["predicted"] = [[1] * 2880] * 4860           # ~14 MB of valid 0/1 samples
    raw = msgpack.packb(body)
    assert len(raw) > 14_000_000
    t0 = time.process_time()
    err = rejects(raw, OccupancyDayPlan)
    assert time.process_time() - t0 < 0.05            # ~10 us on a quiet machine
    assert err.field == "<message>" and "exceed the limit" in err.reason
    err = rejects(raw, OccupancyDayPlan, GENERIC)     # without a run shape too
    assert "exceed the limit" in err.reason


def test_a_map_with_str_and_bytes_keys_is_a_protocol_error() -> None:
    body: dict[typing.Any, typing.Any] = body_of(sample_message(SpotCommand))
    body["extra"] = 1
    body[b"extra2"] = 2
    err = rejects(msgpack.packb(body, use_bin_type=True), SpotCommand)
    assert "binary" in err.reason
    body = body_of(sample_message(SpotCommand))
    body[b""] = 1                                     # an empty bytes key passes max_bin_len=0
    body["zz"] = 1
    err = rejects(msgpack.packb(body, use_bin_type=True), SpotCommand, GENERIC)
    assert "is not a string" in err.reason


def test_non_string_map_keys_are_a_protocol_error() -> None:
    body: dict[typing.Any, typing.Any] = body_of(sample_message(SpotCommand))
    body[7] = 1
    err = rejects(msgpack.packb(body), SpotCommand)
    assert "map keys must be strings" in err.reason


@pytest.mark.parametrize("depth", [1000, 100_000])
@pytest.mark.parametrize("where", ["field", "schema", "extra", "whole"])
def test_deep_nesting_is_a_short_protocol_error(depth: int, where: str) -> None:
    deep = b"\x91" * depth + b"\x00"
    items = [(k, msgpack.packb(v)) for k, v in body_of(sample_message(WeatherActual)).items()]
    if where == "whole":
        raw = deep
    else:
        if where == "field":
            items = [(k, deep if k == "t_out_c" else v) for k, v in items]
        elif where == "schema":
            items = [(k, deep if k == "schema" else v) for k, v in items]
        else:
            items.append(("extra", deep))
        raw = bytes([0x80 | len(items)]) + b"".join(msgpack.packb(k) + v for k, v in items)
    for limits in (RUN, GENERIC):
        rejects(raw, WeatherActual, limits)
        rejects(raw, None, limits)


def test_tick_10_to_the_9_is_rejected_with_or_without_a_run_window() -> None:
    body = body_of(sample_message(WeatherActual))
    body["tick"], body["sim_time_s"] = 10**9, 30 * 10**9
    raw = msgpack.packb(body)
    assert rejects(raw, WeatherActual).field == "tick"                 # outside the run's 0..2880
    assert rejects(raw, WeatherActual, GENERIC).field == "tick"        # above MAX_TICK, so no run needs it
    body["tick"], body["sim_time_s"] = 10**8, 2 * MAX_TIME_S            # MCAP time in ns would overflow
    assert rejects(msgpack.packb(body), WeatherActual, GENERIC).field == "sim_time_s"
    assert MAX_TIME_S * 10**9 < 2**64 and MAX_TICK * 30 <= MAX_TIME_S


def test_integers_beyond_64_bits_and_huge_counts_are_rejected() -> None:
    msg = sample_message(RoomStates)
    body = body_of(msg)
    body["tick"] = 2**64 - 1
    assert rejects(msgpack.packb(body), RoomStates, GENERIC).field == "tick"
    with pytest.raises(ProtocolError, match="tick"):
        encode(dataclasses.replace(msg, tick=MAX_TICK + 1))


def test_tick_window_and_sim_time_consistency() -> None:
    msg = sample_message(WeatherActual)
    raw = encode(dataclasses.replace(msg, tick=100, sim_time_s=3000))
    window = RUN.with_tick_range(99, 101)
    assert decode(raw, WeatherActual, limits=window).tick == 100
    assert rejects(raw, WeatherActual, RUN.with_tick_range(101, 200)).field == "tick"
    bad = encode(dataclasses.replace(msg, tick=100, sim_time_s=3030))
    assert rejects(bad, WeatherActual).field == "sim_time_s"
    with pytest.raises(ValueError):
        RUN.with_tick_range(0, PAPER_SHAPE.n_ticks + 1)


def test_lists_longer_than_the_run_are_named_by_field() -> None:
    body = body_of(sample_message(RoomStates))
    body["t_oc_c"] = body["t_oc_c"] + [21.0]          # six rooms in a five-room run
    err = rejects(msgpack.packb(body), RoomStates)
    assert err.field == "t_oc_c" and "limit of 5" in err.reason
    body = body_of(sample_message(OccupancyDayPlan))
    body["predicted"][2] = body["predicted"][2] + [0]
    raw = msgpack.packb(body)
    # 2881 is beyond every list of the paper run: msgpack's own limit stops it while unpacking
    assert "longer than the limit of 2880" in rejects(raw, OccupancyDayPlan).reason
    # with a 48-h horizon at 30 s (5760 steps) msgpack lets it through and the field's own cap names it
    long_horizon = limits_for(RunShape(n_rooms=5, horizon_steps=5760, n_ticks=2880))
    err = rejects(raw, OccupancyDayPlan, long_horizon)
    assert err.field == "predicted[2]" and "limit of 2880" in err.reason


def test_strings_bins_extensions_duplicates_and_trailing_bytes() -> None:
    body = body_of(sample_message(SpotCommand))
    long = dict(body, source="x" * (PAPER_SHAPE.max_str_bytes + 1))
    assert "string is longer" in rejects(msgpack.packb(long), SpotCommand).reason
    assert "binary" in rejects(msgpack.packb(dict(body, room_id=b"room1"), use_bin_type=True), SpotCommand).reason
    ts = dict(body, fan_speed_m_s=msgpack.Timestamp(1, 0))
    assert "extension" in rejects(msgpack.packb(ts), SpotCommand).reason
    items = [(k, msgpack.packb(v)) for k, v in body.items()]
    items.append(items[3])
    dup = bytes([0x80 | len(items)]) + b"".join(msgpack.packb(k) + v for k, v in items)
    assert "more than once" in rejects(dup, SpotCommand).reason
    assert "trailing" in rejects(encode(sample_message(SpotCommand)) + b"\x00", SpotCommand).reason
    assert "UTF-8" in rejects(msgpack.packb(body)[:-4] + b"\xa3\xed\xb3\xbf", SpotCommand).reason
    assert "empty" in rejects(b"", SpotCommand).reason
    assert "array" in rejects(msgpack.packb([1, 2]), SpotCommand).reason


def test_encode_with_limits_refuses_what_receivers_would_refuse() -> None:
    msg = sample_message(SpotCommand)
    with pytest.raises(ProtocolError, match="bytes exceed the limit"):
        encode(dataclasses.replace(msg, source="x" * 20_000), limits=RUN)
    with pytest.raises(ProtocolError, match="outside this run"):
        encode(dataclasses.replace(msg, tick=PAPER_SHAPE.n_ticks + 1, sim_time_s=30 * (PAPER_SHAPE.n_ticks + 1)),
               limits=RUN)
    encode(dataclasses.replace(msg, source="x" * 20_000))       # no limits: only the schema's rules


def test_run_shape_is_checked() -> None:
    with pytest.raises(ValueError, match="n_rooms"):
        RunShape(n_rooms=0, horizon_steps=1, n_ticks=1)
    with pytest.raises(ValueError, match="wire time limits"):
        RunShape(n_rooms=1, horizon_steps=1, n_ticks=MAX_TICK + 1)
