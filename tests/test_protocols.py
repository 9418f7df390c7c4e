"""The message contract: round trips, validation errors naming the field, JSON Schemas."""
from __future__ import annotations

import json

import jsonschema
import msgpack
import pytest

from thermalsim.protocols import (
    AhuCommand, OccupancyActual, ProtocolError, RoomStates, SpotCommand, Topics, decode, encode, json_schema,
    message_types, topic_type,
)
from thermalsim.protocols.topics import TOPIC_TYPES

HDR = dict(run_id="r1", tick=3, sim_time_s=90, source="plant")


def rooms_msg(**kw):
    base = dict(**HDR, room_ids=("a", "b"), t_oc_c=(21.0, 22.0), t_un_c=(21.0, 21.5), t_return_c=21.25)
    base.update(kw)
    return RoomStates(**base)


def test_round_trip_every_type_has_a_schema():
    m = rooms_msg()
    assert decode(encode(m), RoomStates) == m
    for name, cls in message_types().items():
        schema = json_schema(cls)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert schema["title"] == name


def test_encoded_message_validates_against_its_json_schema():
    m = rooms_msg()
    body = msgpack.unpackb(encode(m))
    jsonschema.validate(body, json_schema(RoomStates))


@pytest.mark.parametrize("mutate, field", [
    (lambda b: b.pop("t_oc_c"), "t_oc_c"),
    (lambda b: b.update(t_oc_c=[21.0, float("nan")]), "t_oc_c[1]"),
    (lambda b: b.update(t_oc_c=[21.0, "x"]), "t_oc_c[1]"),
    (lambda b: b.update(tick=-1), "tick"),
    (lambda b: b.update(tick=True), "tick"),
    (lambda b: b.update(model="three-region"), "model"),
    (lambda b: b.update(extra=1), "extra"),
    (lambda b: b.update(t_oc_c=[21.0]), "t_oc_c"),
    (lambda b: b.update(schema_version=99), "schema_version"),
])
def test_decode_rejects_naming_the_field(mutate, field):
    body = msgpack.unpackb(encode(rooms_msg()))
    mutate(body)
    with pytest.raises(ProtocolError) as ei:
        decode(msgpack.packb(body), RoomStates)
    assert ei.value.field == field
    assert "thermalsim.RoomStates" in str(ei.value)


def test_decode_rejects_garbage_and_wrong_schema():
    with pytest.raises(ProtocolError, match="not valid msgpack"):
        decode(b"\xc1\xc1", RoomStates)
    with pytest.raises(ProtocolError, match="expected a msgpack map"):
        decode(msgpack.packb([1, 2]), RoomStates)
    spot = SpotCommand(**HDR, room_id="a", fan_speed_m_s=0.2, heater_duty=0.0, mode="fan")
    with pytest.raises(ProtocolError, match="this topic carries thermalsim.RoomStates"):
        decode(encode(spot), RoomStates)


def test_encode_validates_ranges():
    with pytest.raises(ProtocolError, match="heater_duty"):
        encode(SpotCommand(**HDR, room_id="a", fan_speed_m_s=0.0, heater_duty=1.5, mode="heater"))
    with pytest.raises(ProtocolError, match="occupied"):
        encode(OccupancyActual(**HDR, room_ids=("a",), occupied=(2,)))


def test_topics_are_run_scoped_and_typed():
    t1, t2 = Topics("run-a"), Topics("run-b")
    assert t1.plant_rooms != t2.plant_rooms
    assert t1.suffix(t1.spot("room1")) == "spot/room1/command"
    assert topic_type("spot/room1/command") is SpotCommand
    assert topic_type("control/ahu") is AhuCommand
    with pytest.raises(KeyError):
        topic_type("plant/unknown")
    with pytest.raises(ValueError):
        Topics("bad/run")
    assert all(cls in message_types().values() for cls in TOPIC_TYPES.values())


def test_committed_schemas_match_code(tmp_path):
    """protocols/schemas/*.json are the published contract; regenerate with tools/gen_schemas.py."""
    from pathlib import Path
    import thermalsim.protocols as p
    folder = Path(p.__file__).parent / "schemas"
    for name, cls in message_types().items():
        committed = json.loads((folder / f"{name}.json").read_text())
        assert committed == json_schema(cls), f"{name}: schema changed; bump SCHEMA_VERSION and regenerate"
