"""Malformed building and scenario files give errors naming the file and the field."""
from __future__ import annotations

import pytest

from thermalsim.building import ConfigError, load_building, paper_building
from thermalsim.scenario import load_scenario, scenario_from_text

GOOD = """
[run]
name = "t"
start_date = 2016-01-15
season = "winter"
[weather]
source = "kitchener-waterloo-2016-01"
[controller]
kind = "schedule"
"""


def test_paper_building_is_the_papers():
    b = paper_building()
    assert b.n_rooms == 5 and len(b.zones) == 1 and b.zones[0].damper == "equal-split"
    assert b.room_params[0].c_room_kj_k == 2000.0 and b.ahu.recirc_max == 0.8


@pytest.mark.parametrize("text, field", [
    ("[building]\n", "building.name"),
    ("[building]\nname='x'\n", "zones"),
    ("[building]\nname='x'\n[[zones]]\nid='z'\nrooms=[]\n", "zones[0].rooms"),
    ("[building]\nname='x'\n[[zones]]\nid='z'\nrooms=[{id='a'},{id='a'}]\n", "zones[0].rooms[1].id"),
    ("[building]\nname='x'\n[params]\nc_room_kj_k=-1\n[[zones]]\nid='z'\nrooms=[{id='a'}]\n", "params"),
    ("[building]\nname='x'\n[params]\nbogus=1\n[[zones]]\nid='z'\nrooms=[{id='a'}]\n", "params.bogus"),
    ("[building]\nname='x'\n[[zones]]\nid='z'\ndamper='magic'\nrooms=[{id='a'}]\n", "zones[0].damper"),
    ("[building]\nname='x'\n[[zones]]\nid='z'\nrooms=[{id='a', params={c_oc_kj_k='big'}}]\n",
     "zones[0].rooms[0].params.c_oc_kj_k"),
    ("[building\n", "<syntax>"),
])
def test_building_errors_name_file_and_field(tmp_path, text, field):
    f = tmp_path / "b.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_building(f)
    assert ei.value.field_path == field
    assert str(f) in str(ei.value)


@pytest.mark.parametrize("patch, field", [
    (("season = \"winter\"", "season = \"autumn\""), "run.season"),
    (("start_date = 2016-01-15", "start_date = \"yesterday\""), "run.start_date"),
    (("kind = \"schedule\"", "kind = \"pid\""), "controller.kind"),
    (("[weather]\nsource = \"kitchener-waterloo-2016-01\"", "[weather]"), "weather.source"),
    (("name = \"t\"", "name = \"t\"\ncolour = 1"), "run.colour"),
])
def test_scenario_errors_name_the_field(patch, field):
    text = GOOD.replace(*patch)
    with pytest.raises(ConfigError) as ei:
        scenario_from_text(text, "s.toml")
    assert ei.value.field_path == field


def test_bundled_scenarios_load():
    for name in ("winter-day", "summer-day"):
        sc = load_scenario(name)
        assert sc.n_ticks == 2880 and sc.spot_enabled


def test_scenario_run_id_is_deterministic():
    assert scenario_from_text(GOOD, "a.toml").run_id == scenario_from_text(GOOD, "b.toml").run_id
    assert scenario_from_text(GOOD, "a").run_id != scenario_from_text(GOOD.replace("name = \"t\"", "name = \"t\"\nseed = 7"), "a").run_id
