"""Parameter recovery from data simulated by the plant (thermalsim.physics), with noise.

Noise: Gaussian, sigma = 0.05 K on every 15-min room-temperature sample (about the
quantisation plus noise of a 0.1-K-resolution room sensor), also on each day's initial
sample from which the day is simulated. Why 2 % is achievable: 14 days give 1330 scored
samples; the Jacobian relative standard errors at this design are about 0.1 % (C, g) and
0.5 % (Q), so 2 % is >= 4 standard errors even for Q (a Monte-Carlo over 8 seeds gave at
most 0.33 %, 0.09 % and 1.09 % error for C, g, Q). The fit has no model error: it uses the
same Euler discretisation at the same 30-s tick. One parameter must be known (the anchor,
see docs/calibration.md): alpha_ex is fixed at its true value.
"""
from __future__ import annotations

import numpy as np
import pytest

from calibrate_synth import TRUE_FLOW_M3_S, TRUE_PARAMS, generate, write_csv_and_mapping
from thermalsim.calibrate import CalibrationData, ModelSpec, fit, load_mapping, load_series
from thermalsim.physics import PAPER_PARAMS

TRUE = {
    "c_room_kj_k": TRUE_PARAMS.c_room_kj_k,
    "heating_gain": TRUE_PARAMS.rho_sigma_kj_m3_k * TRUE_FLOW_M3_S,   # rho sigma v of Eq. 1 [kW/K]
    "q_load_kw": TRUE_PARAMS.q_oc_kw + TRUE_PARAMS.q_ap_kw,
}


def _arrays(s: dict[str, np.ndarray], n_days: int) -> CalibrationData:
    r = lambda a: a.reshape(n_days, -1)  # noqa: E731
    return CalibrationData.from_arrays(t_room_c=r(s["t_room"]), t_out_c=r(s["t_out"]), step_s=900.0,
                                       drive_c=r(s["u"]), occupancy=r(s["occ"]))


def test_recovers_known_parameters_within_2_percent_through_csv(tmp_path) -> None:
    s = generate(n_days=14, noise_k=0.05, seed=3)
    data = load_series(load_mapping(write_csv_and_mapping(tmp_path, s)), min_days=6)
    assert data.n_days == 14 and data.drive and data.has_occupancy
    spec = ModelSpec.for_data(data, fixed={"alpha_ex_kw_k": TRUE_PARAMS.alpha_ex_kw_k})
    r = fit(data, spec)
    for name, true in TRUE.items():
        e = r.estimate(name)
        assert e.value == pytest.approx(true, rel=0.02), (name, e.value, true)
        assert e.identifiable and e.rel_se < 0.01, (name, e.rel_se)
    assert r.rmse_c == pytest.approx(0.05, rel=0.15)          # the fit reaches the noise floor


def test_noise_free_recovery_is_exact() -> None:
    data = _arrays(generate(n_days=4, noise_k=0.0, seed=1), 4)
    r = fit(data, ModelSpec.for_data(data, fixed={"alpha_ex_kw_k": TRUE_PARAMS.alpha_ex_kw_k}))
    for name, true in TRUE.items():
        assert r.value(name) == pytest.approx(true, rel=1e-5), name
    assert r.rmse_c < 1e-6


def test_without_anchor_the_scale_is_flagged_not_identifiable() -> None:
    """Scaling C and every heat coefficient together leaves all temperatures unchanged."""
    data = _arrays(generate(n_days=4, noise_k=0.05, seed=2), 4)
    r = fit(data, ModelSpec.for_data(data, anchor=False))
    assert not r.identifiable
    flagged = [e.name for e in r.estimates if e.status == "NOT identifiable"]
    assert {"c_room_kj_k", "alpha_ex_kw_k"} <= set(flagged)
    w = np.abs(np.array(list(r.weakest_direction.values())))
    assert np.allclose(w, w[0], atol=0.02)                      # equal relative loadings: the common scale
    ratios = {q.name: q.value for q in r.derived()}             # ... while the ratios are still recovered
    assert ratios["time_constant_h"] == pytest.approx(3000.0 / 0.06 / 3600.0, rel=0.02)


def test_two_region_parameters_not_identifiable_from_one_room_air_sensor() -> None:
    s = generate(n_days=4, noise_k=0.02, seed=5, params=PAPER_PARAMS, flow_m3_s=0.05, region="two", sensor="t_un")
    data = _arrays(s, 4)
    r = fit(data, ModelSpec.for_data(data, region="two", sensor="t_un"))
    for name in ("c_oc_kj_k", "alpha_in_kw_k"):
        assert r.estimate(name).status == "NOT identifiable", (name, r.estimate(name))
    w = r.weakest_direction
    # only the ratio C_oc/alpha_in (the occupied region's time constant) is seen
    assert abs(abs(w["c_oc_kj_k"]) - abs(w["alpha_in_kw_k"])) < 0.02 and abs(w["c_oc_kj_k"]) > 0.6
    assert r.estimate("c_room_kj_k").value == pytest.approx(PAPER_PARAMS.c_room_kj_k, rel=0.02)
