"""The point map: the bundled one loads; every mistake is a ConfigError naming file and field;
unit conversions are the textbook ones (hand-computed)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from thermalsim.bms.pointmap import DeviceAnswer, device_problems, load_point_map, bundled_point_map_path
from thermalsim.building import ConfigError
from thermalsim.scenario import load_scenario

BUNDLED = bundled_point_map_path("virtual-5-rooms")


@pytest.fixture(scope="module")
def building():
    return load_scenario("winter-day").building


def test_the_bundled_map_covers_the_paper_building(building):
    pm = load_point_map(BUNDLED, building)
    assert pm.has_desk_temperatures and pm.spot_on_bms and not pm.flow_per_room
    assert pm.device.priority == 10 and pm.watchdog_periods == 2
    assert {p.field for p in pm.writes} >= {"ahu.supply_temp_sp_c", "ahu.recirc_sp", "zones.zone1.flow_sp_m3_s"}
    assert all(p.commandable for p in pm.writes)
    assert pm.get("clock.sim_epoch_s").object_type == "largeAnalogValue"


def test_unit_conversions_are_hand_computed(tmp_path, building):
    pm = load_point_map(BUNDLED, building)
    recirc = pm.get("ahu.recirc_sp")               # percent on the device, fraction on the bus
    assert recirc.to_bus(80.0) == pytest.approx(0.8) and recirc.from_bus(0.25) == pytest.approx(25.0)
    flow = pm.get("rooms.room1.flow_m3_s")         # litres per second on the device
    assert flow.to_bus(236.0) == pytest.approx(0.236)
    path = tmp_path / "f.toml"
    path.write_text(_edit('unit = "degreesCelsius"\nvalid_min = 0.0', 'unit = "degreesFahrenheit"\nvalid_min = 0.0'))
    t_room = load_point_map(path, building).get("rooms.room1.t_room_c")
    assert t_room.to_bus(212.0) == pytest.approx(100.0) and t_room.from_bus(-40.0) == pytest.approx(-40.0)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "map.toml"
    p.write_text(text)
    return p


def _edit(old: str, new: str) -> str:
    text = BUNDLED.read_text()
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.mark.parametrize("old,new,field,words", [
    ('field = "rooms.room1.t_room_c"', 'field = "rooms.room9.t_room_c"', "points[0].field", "not a room"),
    ('field = "rooms.room1.t_room_c"', 'field = "rooms.room1.humidity"', "points[0].field", "unknown field"),
    ('object = "analogInput:1"', 'object = "multiStateValue:1"', "points[0].object", "not one ThermalSim"),
    ('object = "analogInput:1"', 'object = "analogInput"', "points[0].object", "objectType:instance"),
    ('unit = "degreesCelsius"\nvalid_min = 0.0\nvalid_max = 45.0', 'unit = "kilowatts"', "points[0].unit",
     "not a temperature unit"),
    ('priority = 10', 'priority = 5', "device.priority", "life"),
    ('address = "127.0.0.1:47809"', 'address = "127.0.0.1"', "device.address", "host:port"),
    ('object = "analogValue:1"', 'object = "analogInput:77"', None, "commandable"),
    ('periods = 2', 'periods = 0', "watchdog.periods", "1..100"),
])
def test_a_bad_map_is_refused_naming_file_and_field(tmp_path, building, old, new, field, words):
    path = _write(tmp_path, _edit(old, new))
    with pytest.raises(ConfigError) as err:
        load_point_map(path, building)
    assert str(path) in str(err.value) and words in str(err.value)
    if field:
        assert err.value.field_path == field


def test_coverage_rules(tmp_path, building):
    # a room without its air temperature
    text = re.sub(r'\n\[\[points\]\]\nfield = "rooms.room3.t_room_c"\n[^\[]*', "\n", BUNDLED.read_text())
    with pytest.raises(ConfigError, match="rooms.room3.t_room_c"):
        load_point_map(_write(tmp_path, text), building)
    # desk sensors for some rooms only
    text = re.sub(r'\n\[\[points\]\]\nfield = "rooms.room2.t_desk_c"\n[^\[]*', "\n", BUNDLED.read_text())
    with pytest.raises(ConfigError, match="for every room or for none"):
        load_point_map(_write(tmp_path, text), building)
    # a reading with command bounds
    with pytest.raises(ConfigError, match="command points only"):
        load_point_map(_write(tmp_path, _edit('valid_min = 0.0\nvalid_max = 45.0', 'max = 45.0')), building)
    # the same object twice
    with pytest.raises(ConfigError, match="already mapped"):
        load_point_map(_write(tmp_path, _edit('object = "analogInput:2"', 'object = "analogInput:1"')), building)


def test_device_problems_name_unknown_objects_wrong_units_and_unwritable_points(building):
    pm = load_point_map(BUNDLED, building)
    answers = {p.field: DeviceAnswer(True, p.unit, p.commandable) for p in pm.points}
    assert device_problems(pm, answers) == []
    answers["rooms.room2.t_room_c"] = DeviceAnswer(False, error="object: unknown-object")
    answers["ahu.t_return_c"] = DeviceAnswer(True, "degreesFahrenheit")
    answers["ahu.supply_temp_sp_c"] = DeviceAnswer(True, "degreesCelsius", has_priority_array=False)
    problems = {e.field_path: str(e) for e in device_problems(pm, answers)}
    t_room, t_ret, sp = (pm.get(f) for f in ("rooms.room2.t_room_c", "ahu.t_return_c", "ahu.supply_temp_sp_c"))
    assert "unknown-object" in problems[f"points[{t_room.index}].object"]
    assert "degreesFahrenheit" in problems[f"points[{t_ret.index}].unit"]
    assert "not commandable" in problems[f"points[{sp.index}].object"]
