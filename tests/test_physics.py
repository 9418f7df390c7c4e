"""Physics against hand-derived results (docs/physics.md; paper Eqs. 1, 4-8, 10, 11)."""
from __future__ import annotations

import numpy as np
import pytest

from thermalsim.physics import (
    PAPER_PARAMS, ComfortBand, RoomState, ahu_power, energy_kwh, linear_pmv, mixed_air_temperature,
    single_region_step, steady_state_single_region, two_region_step,
)
from thermalsim.physics.comfort import FAN_MAX_USEFUL_M_S, fan_cooling_effect, fan_speed_for_effect
from thermalsim.physics.thermal import euler_stability_limit_s, steady_delta_k, two_region_derivatives

P = PAPER_PARAMS
RHO_SIGMA = 1.204 * 1.003  # kJ/(m3 K), paper Table 2


def test_eq1_single_step_by_hand():
    # C (T+ - T)/tau = rho sigma v (u - T) + alpha_ex (T_ex - T) + (Q_oc + Q_ap) O
    # T=20, u=30, v=0.1, T_ex=0, O=1, tau=30: heat = 1.207612*10*0.1... computed by hand:
    heat = RHO_SIGMA * 0.1 * (30 - 20) + 0.048 * (0 - 20) + 0.2 * 1
    expected = 20 + 30 * heat / 2000.0
    got = single_region_step(20.0, supply_temp_c=30.0, room_flow_m3_s=0.1, t_out_c=0.0, occupied=1, tau_s=30,
                             params=P)
    assert got == pytest.approx(expected, abs=1e-12)
    assert expected == pytest.approx(20.0 + 30 * (1.207612 - 0.96 + 0.2) / 2000.0, abs=1e-9)


def test_eq1_steady_state_for_constant_inputs():
    # fixed point: T* = (g u + alpha_ex T_ex + Q) / (g + alpha_ex), g = rho sigma v
    g = RHO_SIGMA * 0.236
    t_star = (g * 15.0 + 0.048 * 30.0 + 0.2) / (g + 0.048)
    assert steady_state_single_region(supply_temp_c=15.0, room_flow_m3_s=0.236, t_out_c=30.0, occupied=1,
                                      params=P) == pytest.approx(t_star)
    t = np.array([21.0])
    for _ in range(20000):   # 1 week at 30 s; time constant C/(g+alpha_ex) ~ 6000 s
        t = single_region_step(t, supply_temp_c=15.0, room_flow_m3_s=0.236, t_out_c=30.0, occupied=1, tau_s=30,
                               params=P)
    assert t[0] == pytest.approx(t_star, abs=1e-9)


def test_two_region_steady_offset_is_q_over_alpha_in():
    # Delta* = (Q_oc O + Q_he S_he) / alpha_in  (Eq. 5 at rest)
    for occ, duty in [(1, 0.0), (1, 1.0), (0, 0.5), (1, 0.3)]:
        expected = (0.1 * occ + 0.7 * duty) / 0.1425
        assert steady_delta_k(occupied=occ, heater_duty=duty, params=P) == pytest.approx(expected)
        s = RoomState.uniform(1, 21.0)
        for _ in range(8000):  # C_oc/alpha_in = 1404 s; 8000 steps = 67 h
            s = two_region_step(s, supply_temp_c=25.0, room_flow_m3_s=0.05, t_out_c=-5.0, occupied=occ,
                                heater_duty=duty, tau_s=30, params=P)
        assert s.delta_k[0] == pytest.approx(expected, abs=1e-9)
        assert s.t_oc_c[0] == pytest.approx(s.t_un_c[0] + expected, abs=1e-9)


def test_two_region_conserving_energy_balance():
    # Stored energy C T_un + C_oc Delta changes by exactly the heat supplied over the steps.
    rng = np.random.default_rng(0)
    s = RoomState.uniform(3, 21.0)
    supplied_kj = np.zeros(3)
    e0 = P.c_room_kj_k * s.t_un_c + P.c_oc_kj_k * s.delta_k
    for _ in range(500):
        u, v, tex = rng.uniform(12, 35), rng.uniform(0, 0.5, 3), rng.uniform(-20, 30)
        o, sh = rng.integers(0, 2, 3), rng.uniform(0, 1, 3)
        supplied_kj += 30 * (RHO_SIGMA * v * (u - s.t_un_c) + 0.048 * (tex - s.t_un_c) + (0.1 + 0.1) * o + 0.7 * sh)
        s = two_region_step(s, supply_temp_c=u, room_flow_m3_s=v, t_out_c=tex, occupied=o, heater_duty=sh, tau_s=30,
                            params=P)
    e1 = P.c_room_kj_k * s.t_un_c + P.c_oc_kj_k * s.delta_k
    np.testing.assert_allclose(e1 - e0, supplied_kj, rtol=0, atol=1e-8)


def test_two_region_without_heater_matches_single_region_at_steady_state():
    s = RoomState.uniform(1, 21.0)
    t = np.array([21.0])
    for _ in range(30000):
        s = two_region_step(s, supply_temp_c=20.0, room_flow_m3_s=0.236, t_out_c=-10.0, occupied=1, heater_duty=0,
                            tau_s=30, params=P)
        t = single_region_step(t, supply_temp_c=20.0, room_flow_m3_s=0.236, t_out_c=-10.0, occupied=1, tau_s=30,
                               params=P)
    assert s.t_un_c[0] == pytest.approx(t[0], abs=1e-9)


def test_conserving_form_is_step_independent_literal_is_not():
    """docs/pitfalls.md §1: Eq. 7 as printed scales with tau; the ODE form converges."""
    def run(form: str, tau: int) -> RoomState:
        s = RoomState(np.array([20.0]), np.array([2.0]), np.array([20.0]))
        for _ in range(3600 // tau):
            s = two_region_step(s, supply_temp_c=20.0, room_flow_m3_s=0.0, t_out_c=20.0, occupied=0, heater_duty=0,
                                tau_s=tau, params=P, form=form)
        return s
    c30, c600 = run("conserving", 30), run("conserving", 600)
    assert abs(c30.t_un_c[0] - c600.t_un_c[0]) < 0.01          # same physics at either step
    # literal: T_un - T_hv = tau alpha_in/(C - C_oc) Delta(t-1): 0.0024 Delta at 30 s, 0.0475 Delta at 600 s
    s = RoomState(np.array([20.0]), np.array([2.0]), np.array([20.0]))
    l30 = two_region_step(s, supply_temp_c=20, room_flow_m3_s=0, t_out_c=20, occupied=0, heater_duty=0, tau_s=30,
                          params=P, form="literal")
    l600 = two_region_step(s, supply_temp_c=20, room_flow_m3_s=0, t_out_c=20, occupied=0, heater_duty=0, tau_s=600,
                           params=P, form="literal")
    assert (l30.t_un_c - l30.t_base_c)[0] == pytest.approx(30 * 0.1425 / 1800 * 2.0)
    assert (l600.t_un_c - l600.t_base_c)[0] == pytest.approx(600 * 0.1425 / 1800 * 2.0)
    assert 30 * 0.1425 / 1800 == pytest.approx(0.002375)
    assert 600 * 0.1425 / 1800 == pytest.approx(0.0475)


def test_euler_stable_at_30s():
    assert euler_stability_limit_s(P, 4.0) > 300  # 30 s is far below the monotone limit


def test_ahu_power_by_hand_heating_and_cooling():
    # Heating: V = 1.18, u = 30, T_return = 20, T_ex = -10, r = 0.8 -> T_mx = 14, T_cu = 14
    t_mx = float(mixed_air_temperature(20.0, -10.0, 0.8))
    assert t_mx == pytest.approx(14.0)
    p = ahu_power(total_flow_m3_s=1.18, supply_temp_c=30.0, t_mixed_c=t_mx, heater_duty_sum=2.0, params=P)
    assert p.heating_kw == pytest.approx(RHO_SIGMA * 1.18 * 16.0 / 0.9)
    assert p.cooling_kw == 0.0
    assert p.fan_kw == pytest.approx(0.094 * 1.18 ** 2)
    assert p.spot_heater_kw == pytest.approx(1.4)
    assert p.total_kw == pytest.approx(RHO_SIGMA * 1.18 * 16 / 0.9 + 0.094 * 1.3924 + 1.4)
    # Cooling: u = 15, T_mx = 26 -> T_cu = 15, cooling only
    p = ahu_power(total_flow_m3_s=0.5, supply_temp_c=15.0, t_mixed_c=26.0, heater_duty_sum=0.0, params=P)
    assert (p.heating_kw, p.t_coil_c) == (0.0, 15.0)
    assert p.cooling_kw == pytest.approx(RHO_SIGMA * 0.5 * 11.0 / 0.9)
    # No flow: no power
    assert ahu_power(total_flow_m3_s=0.0, supply_temp_c=20.0, t_mixed_c=5.0, heater_duty_sum=0, params=P).total_kw == 0


def test_energy_is_sum_p_tau_over_3600():
    power = np.array([1.0, 2.0, 3.0, 0.0])
    assert energy_kwh(power, 30) == pytest.approx(6.0 * 30 / 3600)
    assert energy_kwh(np.full(2880, 4.0), 30) == pytest.approx(96.0)   # 4 kW for 24 h


def test_linear_pmv_bounds_and_fan():
    winter, summer = ComfortBand.for_season("winter"), ComfortBand.for_season("summer")
    assert winter.pmv_low == pytest.approx(0.2466 * 21 - 5.4668)
    assert summer.pmv_high == pytest.approx(0.2466 * 25 - 5.4668)
    assert linear_pmv(24.0, 0.5) == pytest.approx(0.2466 * 24 - 1.4075 * 0.5 + 0.581 * 0.25 - 5.4668)
    assert FAN_MAX_USEFUL_M_S == pytest.approx(1.4075 / (2 * 0.581))
    v = np.linspace(0, FAN_MAX_USEFUL_M_S, 50)
    assert np.all(np.diff(fan_cooling_effect(v)) > 0)     # monotone on [0, P2/(2 P3)]
    np.testing.assert_allclose(fan_speed_for_effect(fan_cooling_effect(v)), v, atol=1e-6)
