"""The one plant kernel (thermalsim.physics.plant) against hand-derived single ticks."""
from __future__ import annotations

import numpy as np
import pytest

from thermalsim.building import load_building
from thermalsim.physics import PAPER_PARAMS, RoomState
from thermalsim.physics.plant import PlantInputs, clip_command, measure, plant_tick
from thermalsim.scenario import bundled_building_path

RHO_SIGMA = 1.204 * 1.003          # kJ/(m3 K), paper Table 2


def _stacked(n: int):
    b = load_building(bundled_building_path("paper-5-rooms"))
    return b, b.stacked_params() if n == 5 else None


def test_one_tick_by_hand_conserving_form():
    """One room at 20 degC, Delta = 0, u = 30 degC, v = 0.1 m3/s, T_ex = 0, occupied, no heater, r = 0.5."""
    s = RoomState.uniform(1, 20.0)
    got = plant_tick(s, PlantInputs(supply_temp_c=30.0, recirc_fraction=0.5, room_flow_m3_s=np.array([0.1]),
                                    t_out_c=0.0, occupied=np.array([1.0]), heater_duty=np.array([0.0])),
                     model="two-region-conserving", tau_s=30.0, room_params=PAPER_PARAMS, ahu_params=PAPER_PARAMS)
    # C dT/dt = rho sigma v (u - T) + alpha_ex (T_ex - T) + Q_ap O + alpha_in Delta
    d_t = 30.0 / 2000.0 * (RHO_SIGMA * 0.1 * 10.0 + 0.048 * (0.0 - 20.0) + 0.1)
    assert got.state.t_un_c[0] == pytest.approx(20.0 + d_t, abs=1e-12)
    assert got.state.delta_k[0] == pytest.approx(30.0 / 200.0 * 0.1, abs=1e-12)   # C_oc dDelta/dt = Q_oc O
    # Eq. 8 with the state at t_k: T_mx = 0.5*20 + 0.5*0 = 10, T_cu = min(30, 10) = 10
    assert got.power.t_mixed_c == pytest.approx(10.0) and got.power.t_coil_c == pytest.approx(10.0)
    assert got.power.heating_kw == pytest.approx(RHO_SIGMA * 0.1 * 20.0 / 0.9)
    assert got.power.cooling_kw == 0.0
    assert got.power.fan_kw == pytest.approx(0.094 * 0.1 ** 2)
    assert got.power.spot_heater_kw == 0.0 and got.total_flow_m3_s == pytest.approx(0.1)


def test_spot_heater_power_is_part_of_eq8_per_room():
    b, params = _stacked(5)
    s = RoomState.uniform(5, 21.0)
    duty = np.array([1.0, 0.5, 0.0, 0.0, 0.25])
    got = plant_tick(s, PlantInputs(supply_temp_c=21.0, recirc_fraction=0.8, room_flow_m3_s=np.zeros(5), t_out_c=21.0,
                                    occupied=np.ones(5), heater_duty=duty),
                     model="two-region-conserving", tau_s=30.0, room_params=params, ahu_params=b.ahu_params)
    assert got.power.spot_heater_kw == pytest.approx(0.7 * 1.75)            # Q_he sum S_he
    assert got.power.total_kw == pytest.approx(0.7 * 1.75)                  # no flow: nothing else
    # the heater warms the occupied region: C_oc dDelta/dt = Q_oc O + Q_he S_he
    np.testing.assert_allclose(got.state.delta_k, 30.0 / 200.0 * (0.1 + 0.7 * duty), atol=1e-12)
    seen = measure(got.state)
    np.testing.assert_allclose(seen.t_desk_c - seen.t_room_c, got.state.delta_k, atol=1e-12)
    assert seen.t_return_c == pytest.approx(float(np.mean(got.state.t_un_c)))


def test_single_region_counts_the_heater_but_has_no_occupied_region():
    s = RoomState.uniform(1, 20.0)
    got = plant_tick(s, PlantInputs(supply_temp_c=20.0, recirc_fraction=0.8, room_flow_m3_s=np.array([0.0]),
                                    t_out_c=20.0, occupied=np.array([1.0]), heater_duty=np.array([1.0])),
                     model="single-region", tau_s=30.0, room_params=PAPER_PARAMS, ahu_params=PAPER_PARAMS)
    assert got.state.delta_k[0] == 0.0
    assert got.state.t_un_c[0] == pytest.approx(20.0 + 30.0 / 2000.0 * (0.1 + 0.1))   # (Q_oc + Q_ap) O, Eq. 1
    assert got.power.spot_heater_kw == pytest.approx(0.7)
    with pytest.raises(ValueError, match="unknown plant model"):
        plant_tick(s, PlantInputs(20.0, 0.8, np.array([0.0]), 20.0, np.array([1.0]), np.array([0.0])), model="x",
                   tau_s=30.0, room_params=PAPER_PARAMS, ahu_params=PAPER_PARAMS)


def test_clip_command_reports_every_clip():
    b, _ = _stacked(5)
    u, r, flows, notes = clip_command(b, 40.0, 0.9, np.array([1.0, 1.0, 1.0, 1.0, 2.0]))
    assert u == 35.0 and r == 0.8
    assert flows.sum() == pytest.approx(4.0) and np.ptp(flows) == 0.0        # scaled to the zone max, equal split
    assert any("supply_temp_c" in n for n in notes) and any("recirc" in n for n in notes)
    assert any("flow" in n for n in notes) and any("equal split" in n for n in notes)
    assert clip_command(b, 20.0, 0.5, np.full(5, 0.2))[3] == []


def test_the_kernels_mean_is_numpys_bit_for_bit() -> None:
    """plant._mean (the return-air mean, twice a tick) must equal np.mean exactly, for any
    number of rooms: recordings are compared byte for byte."""
    from thermalsim.physics.plant import _mean

    rng = np.random.default_rng(11)
    for n in range(1, 40):
        for scale in (1e-3, 1.0, 1e3):
            x = rng.normal(20.0, 5.0, size=n) * scale
            assert _mean(x) == float(np.mean(x))
            assert float(np.add.reduce(x)) == float(np.sum(x))
