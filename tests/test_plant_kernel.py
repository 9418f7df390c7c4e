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


def test_the_kernels_sum_is_numpys_bit_for_bit() -> None:
    """plant._sum (flows, return air, heater power on lists) equals np.add.reduce exactly, for
    every room count (numpy adds < 8 values in sequence, more pairwise), signed zeros included."""
    from thermalsim.physics.plant import _sum

    rng = np.random.default_rng(5)
    for n in range(0, 20):
        for _ in range(300):
            x = rng.uniform(-1.0, 1.0, size=n) * 10.0 ** rng.integers(-3, 17, size=n)
            want = float(np.add.reduce(x))
            got = _sum(x.tolist())
            assert got == want and np.signbit(got) == np.signbit(want), (n, x)
    assert np.signbit(_sum([-0.0, -0.0])) == np.signbit(np.add.reduce(np.array([-0.0, -0.0])))


def _array_tick(state: RoomState, inputs: PlantInputs, model: str, params, ahu) -> tuple:
    """The tick written with the array functions of thermalsim.physics (Eqs. 1, 4-7, 8): what
    the kernel computed before it worked room by room on floats."""
    from thermalsim.physics.power import ahu_power, mixed_air_temperature
    from thermalsim.physics.thermal import single_region_step, two_region_step

    kw = dict(supply_temp_c=inputs.supply_temp_c, room_flow_m3_s=inputs.room_flow_m3_s, t_out_c=inputs.t_out_c,
              occupied=inputs.occupied, tau_s=30, params=params)
    if model == "single-region":
        t = single_region_step(state.t_base_c, **kw)
        nxt = RoomState(t_base_c=t, delta_k=np.zeros_like(t), t_un_c=t.copy())
    else:
        nxt = two_region_step(state, heater_duty=inputs.heater_duty, form=model.removeprefix("two-region-"), **kw)
    flow = float(np.add.reduce(inputs.room_flow_m3_s))
    t_mx = float(mixed_air_temperature(np.array(float(np.mean(state.t_un_c))), inputs.t_out_c, inputs.recirc_fraction))
    p = ahu_power(total_flow_m3_s=flow, supply_temp_c=inputs.supply_temp_c, t_mixed_c=t_mx,
                  heater_duty_sum=inputs.heater_duty, params=ahu, q_he_kw=params.q_he_kw)
    return nxt, p, flow


@pytest.mark.parametrize("model", ["two-region-conserving", "two-region-literal", "single-region"])
@pytest.mark.parametrize("n_rooms", [1, 5, 9])
def test_the_float_kernel_equals_the_array_equations_bit_for_bit(model: str, n_rooms: int) -> None:
    """PlantKernel.step (room by room on floats) against the array forms of Eqs. 1, 4-7 and 8,
    over random states and inputs with per-room parameters: every float identical (recordings
    are pinned byte for byte)."""
    from dataclasses import fields, replace

    from thermalsim.physics.plant import PlantKernel

    rng = np.random.default_rng(n_rooms)
    base = PAPER_PARAMS
    params = replace(base, **{f.name: getattr(base, f.name) * rng.uniform(0.7, 1.3, n_rooms)
                              for f in fields(base) if f.name not in ("eta_heating", "eta_cooling", "k_fan_kw_s2_m6")})
    kernel = PlantKernel(model=model, tau_s=30, room_params=params, ahu_params=base, n_rooms=n_rooms)
    for _ in range(200):
        t = rng.uniform(10.0, 30.0, n_rooms)
        state = RoomState(t_base_c=t, delta_k=rng.uniform(0.0, 2.0, n_rooms), t_un_c=t + rng.uniform(0, 0.01, n_rooms))
        inputs = PlantInputs(supply_temp_c=float(rng.uniform(12, 35)), recirc_fraction=float(rng.uniform(0, 0.8)),
                             room_flow_m3_s=rng.uniform(0, 0.5, n_rooms), t_out_c=float(rng.uniform(-30, 35)),
                             occupied=rng.integers(0, 2, n_rooms).astype(float), heater_duty=rng.uniform(0, 1, n_rooms))
        got = kernel.step(state, inputs)
        want_state, want_power, want_flow = _array_tick(state, inputs, model, params, base)
        for name in ("t_base_c", "delta_k", "t_un_c"):
            assert getattr(got.state, name).tobytes() == getattr(want_state, name).tobytes(), name
        assert got.power == want_power and got.total_flow_m3_s == want_flow


def test_the_kernels_power_is_the_dataclass_ahu_power_and_ahu_power_kw_bit_for_bit():
    """``ahu_power_terms`` (the AHU constants unpacked once) builds ``AhuPower`` without the
    frozen dataclass's ``__init__``: an equal instance, the same ``__dict__`` order, and the
    same floats as ``ahu_power_kw`` (Eq. 8) for heating, cooling and no flow."""
    from thermalsim.physics.params import PhysicalParams
    from thermalsim.physics.power import AhuPower, ahu_power_kw, ahu_power_terms

    p = PhysicalParams()
    for v, u, t_mx, spot in ((0.5, 30.0, 12.3, 1.25), (0.25, 14.0, 22.0, 0.0), (0.0, 20.0, 20.0, 0.5)):
        got = ahu_power_terms(v, u, t_mx, spot, p.rho_sigma_kj_m3_k, p.eta_heating, p.eta_cooling, p.k_fan_kw_s2_m6)
        want = ahu_power_kw(total_flow_m3_s=v, supply_temp_c=u, t_mixed_c=t_mx, spot_heater_kw=spot, params=p)
        t_cu = min(u, t_mx)
        g = p.rho_kg_m3 * p.sigma_kj_kg_k * v
        literal = AhuPower(heating_kw=g * (u - t_cu) / p.eta_heating, cooling_kw=g * (t_mx - t_cu) / p.eta_cooling,
                           fan_kw=p.k_fan_kw_s2_m6 * v * v, spot_heater_kw=spot, t_mixed_c=t_mx, t_coil_c=t_cu)
        assert type(got) is AhuPower and got == want == literal
        assert list(vars(got).items()) == list(vars(literal).items())
        assert got.total_kw == literal.total_kw
