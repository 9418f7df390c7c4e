"""The MPC's state estimator (thermalsim.control.estimator): exact from measurements only."""
from __future__ import annotations

import numpy as np
import pytest

from thermalsim.building import load_building
from thermalsim.control.estimator import DeltaObserver
from thermalsim.physics import PAPER_PARAMS, RoomState
from thermalsim.physics.plant import PlantInputs, measure, plant_tick
from thermalsim.scenario import bundled_building_path


def test_one_tick_by_hand():
    obs = DeltaObserver(PAPER_PARAMS, "two-region-conserving", 30.0, 1)
    obs.advance(np.array([1.0]), np.array([0.5]))
    # C_oc dDelta/dt = Q_oc O + Q_he S - alpha_in Delta, from Delta = 0: 30/200 * (0.1 + 0.35)
    assert obs.delta_k[0] == pytest.approx(30.0 / 200.0 * 0.45, abs=1e-15)
    t_base, delta = obs.state(np.array([21.3]))
    assert t_base[0] == 21.3 and delta[0] == obs.delta_k[0]


@pytest.mark.parametrize("model", ["two-region-conserving", "two-region-literal", "single-region"])
def test_reproduces_the_plant_state_from_measurements(model):
    b = load_building(bundled_building_path("paper-5-rooms"))
    params = b.stacked_params()
    rng = np.random.default_rng(3)
    state = RoomState.uniform(5, 21.0)
    obs = DeltaObserver(params, model, 30.0, 5)
    worst = 0.0
    for _ in range(500):
        seen = measure(state)                                  # what the controller gets
        t_base, delta = obs.state(seen.t_room_c)
        worst = max(worst, float(np.abs(t_base - state.t_base_c).max()), float(np.abs(delta - state.delta_k).max()))
        occ, duty = rng.integers(0, 2, 5).astype(float), rng.uniform(0, 1, 5)
        state = plant_tick(state, PlantInputs(rng.uniform(12, 35), 0.8, rng.uniform(0, 0.8, 5), rng.uniform(-20, 30),
                                              occ, duty),
                           model=model, tau_s=30.0, room_params=params, ahu_params=b.ahu_params).state
        obs.advance(occ, duty)
    if model == "two-region-conserving":
        assert worst == 0.0                                    # the plant's own recursion: bit for bit
    else:
        assert worst < 1e-12


def test_a_wrong_start_decays_with_the_occupied_region_time_constant():
    obs = DeltaObserver(PAPER_PARAMS, "two-region-conserving", 30.0, 1, initial_delta_k=1.0)
    truth = DeltaObserver(PAPER_PARAMS, "two-region-conserving", 30.0, 1)
    for _ in range(140):                                       # 70 min
        obs.advance(np.array([1.0]), np.array([0.2]))
        truth.advance(np.array([1.0]), np.array([0.2]))
    # the error obeys e(k+1) = (1 - tau alpha_in / C_oc) e(k): C_oc / alpha_in = 1404 s
    assert (obs.delta_k - truth.delta_k)[0] == pytest.approx((1 - 30 * 0.1425 / 200) ** 140, rel=1e-9)
