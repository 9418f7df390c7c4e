"""Causality, asserted on a recording (docs/causality.md): the state at t_{k+1} is the plant
step of the state at t_k with exactly the tick-k inputs; commands hold from their decision
tick; SPOT sees the state at t_k and the occupancy of tick k."""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from thermalsim.physics.thermal import RoomState, two_region_step
from thermalsim.recording.reader import decoded_messages
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario
from thermalsim.services.spot.core import heater_duty


def test_recorded_stream_obeys_the_tick_rule(make_scenario, tmp_path):
    sc = load_scenario(make_scenario("causal", hours=3.0, controller="reactive", spot=True))
    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    by = defaultdict(dict)
    for topic, m in decoded_messages(path):
        by[topic.split("/", 2)[2]][m.tick] = m
    rooms, state, ahu, cmd, occ, wx = (by[k] for k in ("plant/rooms", "plant/state", "plant/ahu", "control/ahu",
                                                        "occupancy/actual", "weather/actual"))
    params = sc.building.stacked_params()
    n = sc.n_ticks
    assert sorted(rooms) == list(range(n)) and sorted(ahu) == list(range(n))
    assert sorted(cmd) == list(range(0, n, 20))                      # a command every 10 min, at the decision tick
    for k in range(n - 1):
        c = cmd[k - k % 20]
        np.testing.assert_allclose(ahu[k].room_flow_m3_s, c.room_flow_m3_s)   # held [k0, k0 + 20)
        assert ahu[k].supply_temp_c == c.supply_temp_c
        s, x = rooms[k], state[k]
        duty = [by[f"spot/{r}/command"][k].heater_duty for r in sc.rooms]
        nxt = two_region_step(RoomState(np.array(x.t_base_c), np.array(x.delta_k), np.array(s.t_un_c)),
                              supply_temp_c=ahu[k].supply_temp_c, room_flow_m3_s=np.array(ahu[k].room_flow_m3_s),
                              t_out_c=wx[k].t_out_c, occupied=np.array(occ[k].occupied), heater_duty=np.array(duty),
                              tau_s=30, params=params)
        np.testing.assert_allclose(rooms[k + 1].t_un_c, nxt.t_un_c, rtol=0, atol=1e-12)
        np.testing.assert_allclose(state[k + 1].delta_k, nxt.delta_k, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rooms[k + 1].t_oc_c, nxt.t_oc_c, rtol=0, atol=1e-12)   # the desk sensor
        # SPOT at tick k acted on the state at t_k and the actual occupancy of tick k
        for i, r in enumerate(sc.rooms):
            spot = by[f"spot/{r}/command"][k]
            expect = 0.0 if not occ[k].occupied[i] else heater_duty(
                s.t_oc_c[i], s.t_un_c[i], sc.comfort_band.t_low_c, alpha_in_kw_k=0.1425, q_oc_kw=0.1, q_he_kw=0.7)
            assert spot.heater_duty == expect
    # the controller decided at tick k0 from the state at t_k0 (reactive: error on T_oc)
    assert all(cmd[k].tick == k and cmd[k].sim_time_s == 30 * k for k in cmd)
