"""The BMS adapter stands in the plant's place by declaration alone; the command delay and
wall-clock pacing of a simulated plant (hand-derived, and: pacing never changes a result)."""
from __future__ import annotations

import numpy as np
import pytest

from bms_helpers import write_scenario
from thermalsim.deploy.launch import Launcher
from thermalsim.recording.reader import load_run
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.runtime.plan import build_plan
from thermalsim.scenario import load_scenario, scenario_from_text


def test_the_adapter_declares_the_plants_interface_without_its_state(tmp_path):
    bms_path, sim_path = write_scenario(tmp_path, "decl")
    bms_plan, sim_plan = build_plan(load_scenario(bms_path)), build_plan(load_scenario(sim_path))
    bms, plant = bms_plan.spec("bms"), sim_plan.spec("plant")
    assert bms.role == plant.role == "plant"
    assert [(i.topic, i.lag_ticks, i.rate) for i in bms.inputs] == [(i.topic, i.lag_ticks, i.rate) for i in plant.inputs]
    data = lambda spec: {o.topic for o in spec.outputs if not o.topic.startswith(("svc/", "diag/"))}
    assert data(plant) - data(bms) == {"plant/state"} and data(bms) == {"plant/rooms", "plant/ahu"}
    # the rest of the run is unchanged: every other service's declaration is the same
    for name in sim_plan.names:
        if name != "plant" and not sim_plan.spec(name).records_all:
            assert bms_plan.spec(name).inputs == sim_plan.spec(name).inputs
    # the logger records the same scheduled topics, minus the plant's model state
    rec = lambda plan: {i.topic for i in plan.spec("logger").inputs}
    assert rec(sim_plan) - rec(bms_plan) == {"plant/state"}
    # what an access-control configuration grants it follows from the declaration
    acl = bms_plan.graph.access_table("thermalsim/r")
    assert {"thermalsim/r/plant/rooms", "thermalsim/r/plant/ahu", "thermalsim/r/svc/bms/error"} <= set(acl["bms"]["publish"])
    assert {"thermalsim/r/control/ahu", "thermalsim/r/spot/room1/command"} <= set(acl["bms"]["subscribe"])
    assert "thermalsim/r/clock/pacing" in acl["coordinator"]["publish"]
    assert bms_plan.graph.owner_of("clock/pacing") == "coordinator"


def test_a_bms_run_needs_a_point_map_and_wall_clock_pacing(tmp_path):
    bms_path, _ = write_scenario(tmp_path, "need")
    text = bms_path.read_text()
    from thermalsim.building import ConfigError

    with pytest.raises(ConfigError, match="pacing.mode"):
        scenario_from_text(text.replace('mode = "wall-clock"', 'mode = "logical"').replace("speed = 300.0", ""),
                           bms_path)
    no_map = text.replace('[bms]\npoint_map = "map.toml"', "")
    with pytest.raises(ConfigError, match="bms.point_map"):
        build_plan(scenario_from_text(no_map, bms_path))


SCHEDULE = """
[run]
name = "{name}"
start_date = 2016-01-15
days = 1
duration_h = 0.5
seed = 3
season = "winter"
[plant]
command_delay_ticks = {delay}
[weather]
source = "kitchener-waterloo-2016-01"
[occupancy]
source = "bundled"
[controller]
kind = "schedule-original"
[spot]
enabled = true
{pacing}
"""


def test_a_delayed_command_acts_d_ticks_late_and_the_equipment_idles_before(tmp_path):
    """schedule-original commands u = 30 degC, 0.05 m3/s from tick 0; with a delay of 2 ticks the
    plant idles (u = 20 degC, no flow: the BMS relinquish defaults) over ticks 0 and 1."""
    runs = {}
    for d in (0, 2):
        sc = scenario_from_text(SCHEDULE.format(name=f"d{d}", delay=d, pacing=""), tmp_path / f"d{d}.toml")
        runs[d] = load_run(run_inprocess(sc, tmp_path / f"d{d}.mcap", progress=False))
    np.testing.assert_array_equal(runs[2].supply_temp_c[:2], [20.0, 20.0])
    np.testing.assert_array_equal(runs[2].room_flow_m3_s[:2], 0.0)
    assert runs[2].supply_temp_c[2] == runs[0].supply_temp_c[0] == 30.0
    assert runs[2].room_flow_m3_s[2, 0] == pytest.approx(0.01)          # 0.05 m3/s split over 5 rooms
    assert runs[2].power_kw[0] == 0.0 and runs[0].power_kw[0] > 0.0


@pytest.mark.multiprocess
def test_wall_clock_pacing_of_a_simulated_plant_changes_no_result(tmp_path):
    """A simulated plant paced on the wall clock (1000 x: 60 ticks of 30 ms) gives the same
    arrays as the run on logical time; the loop takes at least the paced time and the recording
    carries the pacing report (final, with the speed)."""
    logical = scenario_from_text(SCHEDULE.format(name="pace", delay=1, pacing=""), tmp_path / "l.toml")
    ref = load_run(run_inprocess(logical, tmp_path / "l.mcap", progress=False))
    path = tmp_path / "paced.toml"
    path.write_text(SCHEDULE.format(name="pace", delay=1, pacing='[pacing]\nmode = "wall-clock"\nspeed = 1000.0'))
    sc = load_scenario(path)
    res = Launcher(sc, str(path), tmp_path / "paced", progress=False).run()
    assert res.exit_code == 0, res.message
    paced = load_run(res.mcap_path)
    for name in ("t_un_c", "t_oc_c", "power_kw", "supply_temp_c", "room_flow_m3_s", "heater_duty", "occupied"):
        np.testing.assert_array_equal(getattr(paced, name), getattr(ref, name), err_msg=name)
    assert ref.pacing is None
    assert paced.pacing is not None and paced.pacing["final"] == 1.0 and paced.pacing["speed"] == 1000.0
    assert paced.pacing["ticks_done"] == sc.n_ticks
    result = res.coordinator
    assert result["loop_s"] >= (sc.n_ticks - 2) * 30 / 1000.0       # no tick before its due time (1 tick lead)
