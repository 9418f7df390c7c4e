"""The fast simulator agrees with the plant's own step functions; model-spec rules."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from thermalsim.calibrate import CalibrationData, ModelSpec, one_step_ahead, persistence, simulate, simulate_plant
from thermalsim.calibrate.model import plant_params
from thermalsim.physics import PAPER_PARAMS, single_region_step


def _data(drive: bool, n_days: int = 3, n: int = 96, seed: int = 0, partial: bool = True) -> CalibrationData:
    rng = np.random.default_rng(seed)
    t_room = 21.0 + rng.normal(0, 0.3, (n_days, n))
    shape = (n_days, n)
    kw = dict(drive_c=30.0 + rng.normal(0, 3, shape)) if drive else dict(heating_x=np.abs(rng.normal(5, 3, shape)))
    d = CalibrationData.from_arrays(t_room_c=t_room, t_out_c=rng.normal(3, 3, (n_days, n)), step_s=900.0,
                                    solar_kw_m2=np.clip(rng.normal(0.1, 0.2, (n_days, n)), 0, None),
                                    occupancy=(rng.random((n_days, n)) > 0.5).astype(float), **kw)
    if partial:   # one day starting late and one ending early
        start, end = d.start.copy(), d.end.copy()
        start[1], end[2] = 10, 70
        t = d.t_room_c.copy()
        t[1, :10] = np.nan
        t[2, 70:] = np.nan
        d = dataclasses.replace(d, start=start, end=end, t_room_c=t)
    return d


THETA = {
    "single": dict(c_room_kj_k=2500.0, alpha_ex_kw_k=0.05, heating_gain=0.08, q_load_kw=0.2, solar_aperture_m2=1.5),
    "two": dict(c_room_kj_k=2500.0, alpha_ex_kw_k=0.05, heating_gain=0.08, q_ap_kw=0.1, q_oc_kw=0.12, c_oc_kj_k=200.0,
                alpha_in_kw_k=0.1425, solar_aperture_m2=1.5),
}


@pytest.mark.parametrize("drive", [False, True])
@pytest.mark.parametrize("region,sensor", [("single", "t_un"), ("two", "t_un"), ("two", "t_oc")])
def test_fast_simulator_matches_plant_step_functions(drive: bool, region: str, sensor: str) -> None:
    data = _data(drive)
    spec = ModelSpec(region=region, sensor=sensor, solar=True)  # type: ignore[arg-type]
    theta = np.array([THETA[region][n] for n in spec.names()])
    fast, ref = simulate(spec, theta, data), simulate_plant(spec, theta, data)
    assert np.array_equal(np.isnan(fast), np.isnan(ref))
    ok = np.isfinite(ref)
    assert np.max(np.abs(fast[ok] - ref[ok])) < 1e-9
    assert np.isnan(fast[1, :10]).all() and fast[1, 10] == data.t_room_c[1, 10]    # starts at the measured value
    assert np.isnan(fast[2, 70:]).all()


def test_drive_kind_is_literally_eq1_heating_term() -> None:
    """H = g (u - T) equals the plant's rho sigma v (u - T) with v = g / (rho sigma), u = the drive temperature."""
    data = _data(True, n_days=1, partial=False)
    spec = ModelSpec(solar=False)
    theta = np.array([2500.0, 0.05, 0.08, 0.2])
    p = plant_params(spec, theta)
    t = np.array([data.t_room_c[0, 0]])
    out = [t[0]]
    for k in range(data.n_per_day - 1):
        for _ in range(30):
            t = single_region_step(t, supply_temp_c=data.drive_c[0, k], room_flow_m3_s=0.08 / p.rho_sigma_kj_m3_k,
                                   t_out_c=data.t_out_c[0, k], occupied=data.occupancy[0, k], tau_s=30.0, params=p)
        out.append(t[0])
    assert np.max(np.abs(simulate(spec, theta, data)[0] - np.array(out))) < 1e-9


def test_scaling_c_and_heat_coefficients_leaves_temperatures_unchanged() -> None:
    """The reason an anchor is needed: only ratios to C are observable."""
    data = _data(False, partial=False)
    spec = ModelSpec(solar=True)
    theta = np.array([THETA["single"][n] for n in spec.names()])
    assert np.allclose(simulate(spec, theta, data), simulate(spec, 7.0 * theta, data), atol=1e-10)


def test_capacity_lower_bound_keeps_euler_monotone_at_the_plant_tick() -> None:
    spec = ModelSpec(plant_tau_s=30.0)
    c = spec.parameters()[0]
    assert c.name == "c_room_kj_k" and c.lower >= 30.0 * (2.0 + 10.0)   # tau (alpha_max + g_max)
    assert ModelSpec(region="two").parameters()[5].lower >= 30.0 * 2.0  # C_oc >= tau alpha_in_max


def test_spec_rules() -> None:
    with pytest.raises(ValueError, match="cannot fix"):
        ModelSpec(fixed={"c_oc_kj_k": 100.0})
    with pytest.raises(ValueError, match="whole multiple"):
        ModelSpec(plant_tau_s=40.0).substeps(900.0)
    d = _data(False, partial=False)
    assert ModelSpec.for_data(d).fixed == {"alpha_ex_kw_k": PAPER_PARAMS.alpha_ex_kw_k}
    assert ModelSpec.for_data(d, anchor=False).fixed == {}


def test_baselines() -> None:
    d = _data(False)
    p = persistence(d)
    assert np.allclose(p[0][np.isfinite(p[0])], d.t_room_c[0, 0])
    spec = ModelSpec(solar=True)
    theta = np.array([THETA["single"][n] for n in spec.names()])
    osa = one_step_ahead(spec, theta, d)
    # one step from the measured value equals a one-sample simulation from it
    one = d.subset([0])
    one = dataclasses.replace(one, start=np.array([5]), end=np.array([7]))
    assert osa[0, 6] == pytest.approx(simulate(spec, theta, one)[0, 6], abs=1e-12)
