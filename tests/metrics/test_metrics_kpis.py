"""KPIs (docs/kpis.md) on tiny hand-computed arrays, the stable keys, and incremental == batch."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thermalsim.metrics import (
    KpiAccumulator, compute_kpis, daily_energy_kwh, discomfort_degree_hours, discomfort_pct, discomfort_series,
    energy_kwh, kpi_unit, pmv_series, robustness_pct, robustness_summary, slice_run, spread_std,
    tolerance_suffix, within_limits,
)

P1, P2, P3, P4 = 0.2466, 1.4075, 0.581, 5.4668


def lin(t):  # still-air linear PMV by hand
    return P1 * t - P4


# --------------------------------------------------------------------------------------------
# Eq. 10

def test_energy_eq10_by_hand():
    assert energy_kwh([1.0, 2.0, 3.0], 1800) == pytest.approx(3.0)      # (1+2+3) kW * 0.5 h
    assert energy_kwh([], 30) == 0.0
    assert energy_kwh(np.full(2880, 10.0), 30) == pytest.approx(240.0)   # 10 kW for a day
    with pytest.raises(ValueError, match="NaN"):
        energy_kwh([1.0, float("nan")], 30)


def test_daily_energy_with_partial_last_day():
    np.testing.assert_allclose(daily_energy_kwh([1, 1, 2, 2, 3], 3600, 2), [2.0, 4.0, 3.0])
    with pytest.raises(ValueError):
        daily_energy_kwh([1, 2], 3600, 0)


# --------------------------------------------------------------------------------------------
# Eqs. 11-13

def test_pmv_eq11_by_hand():
    assert pmv_series(20.0, 0.0) == pytest.approx(0.2466 * 20 - 5.4668)
    assert pmv_series(24.0, 0.5) == pytest.approx(5.9184 - 0.70375 + 0.14525 - 5.4668)
    np.testing.assert_allclose(pmv_series([[22.0, 23.0]], [[0.0, 1.0]]),
                               [[lin(22.0), lin(23.0) - P2 + P3]])


def test_discomfort_eq12_by_hand():
    np.testing.assert_allclose(discomfort_series([-0.5, 0.0, 0.5, 0.3], -0.2, 0.3), [0.3, 0.0, 0.2, 0.0], atol=1e-15)
    d = discomfort_series([np.nan, 1.0], -0.2, 0.3)
    assert np.isnan(d[0]) and d[1] == pytest.approx(0.7)


def test_discomfort_eq13_counts_only_actual_occupancy():
    pmv = [-0.5, 0.0, 0.5, 0.3, 1.0]
    occ = [1, 1, 1, 0, 0]   # the 1.0 miss happens in an empty room: not counted
    assert discomfort_pct(pmv, occ, -0.2, 0.3) == pytest.approx(200 / 3)
    assert math.isnan(discomfort_pct(pmv, [0] * 5, -0.2, 0.3))
    # NaN PMV while empty is fine; while occupied it is an error
    assert discomfort_pct([np.nan, 0.0], [0, 1], -0.2, 0.3) == 0.0
    with pytest.raises(ValueError, match="NaN at 1 occupied"):
        discomfort_pct([np.nan, 0.0], [1, 1], -0.2, 0.3)
    with pytest.raises(ValueError, match="0/1"):
        discomfort_pct([0.0], [2], -0.2, 0.3)


def test_discomfort_tolerance_variant():
    t = np.array([23.005, 23.02, 20.985, 22.0])   # misses of 0.005, 0.02, 0.015 K and none
    pmv = lin(t)
    lo, hi = lin(21.0), lin(23.0)
    assert discomfort_pct(pmv, [1, 1, 1, 1], lo, hi) == pytest.approx(75.0)
    assert discomfort_pct(pmv, [1, 1, 1, 1], lo, hi, tolerance_k=0.01) == pytest.approx(50.0)
    assert discomfort_pct(pmv, [1, 1, 1, 1], lo, hi, tolerance_k=0.03) == 0.0
    with pytest.raises(ValueError):
        discomfort_pct(pmv, [1, 1, 1, 1], lo, hi, tolerance_k=-0.01)


def test_pooled_is_all_occupied_room_samples_not_mean_of_rooms():
    # room A: 1 occupied sample, missed (100 %); room B: 3 occupied samples, all fine (0 %)
    pmv = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    occ = np.array([[1, 1], [0, 1], [0, 1]])
    assert discomfort_pct(pmv, occ, -0.2, 0.3) == pytest.approx(25.0)   # 1 of 4, not (100 + 0)/2
    np.testing.assert_allclose(discomfort_pct(pmv, occ, -0.2, 0.3, axis=0), [100.0, 0.0])
    per_room = discomfort_pct(pmv, np.array([[1, 0], [0, 0], [0, 0]]), -0.2, 0.3, axis=0)
    assert per_room[0] == 100.0 and np.isnan(per_room[1])


def test_degree_hours_by_hand():
    pmv = lin(np.array([24.0, 24.0, 20.5, 30.0]))
    occ = [1, 1, 1, 0]          # 1 K + 1 K + 0.5 K over three half hours; the empty 30 degC is ignored
    assert discomfort_degree_hours(pmv, occ, lin(21.0), lin(23.0), 1800) == pytest.approx(1.25)
    assert discomfort_degree_hours(pmv, [0, 0, 0, 0], lin(21.0), lin(23.0), 1800) == 0.0


# --------------------------------------------------------------------------------------------
# Eq. 14

def test_robustness_eq14_both_limits_inclusive():
    e = [100.0, 115.0, 125.0, 90.0, 106.0]
    d = [10.0, 14.0, 10.0, 16.0, 15.0]
    # (−5, 0) in; (10, 4) in; (20, 0) in at the limit; (−15, 6) out on comfort; (1, 5) in at the limit
    np.testing.assert_array_equal(within_limits(e, d, 105.0, 10.0), [True, True, True, False, True])
    assert robustness_pct(e, d, 105.0, 10.0) == pytest.approx(80.0)
    assert robustness_pct(e, d, 105.0, 10.0, energy_tol_kwh=10.0, discomfort_tol_pp=5.0) == pytest.approx(60.0)
    assert math.isnan(robustness_pct([], [], 1.0, 1.0))


def test_robustness_nan_rules():
    # NaN energy -> outside; both discomforts NaN (nobody there in any run) -> comfort test passes
    assert robustness_pct([100.0, np.nan], [np.nan, np.nan], 100.0, np.nan) == pytest.approx(50.0)
    # only one of D, D_ref NaN -> outside
    assert robustness_pct([100.0], [np.nan], 100.0, 3.0) == 0.0
    assert robustness_pct([100.0], [3.0], 100.0, np.nan) == 0.0


def test_paper_example_shape_and_spread():
    # 15 patterns of which 9 within limits -> 60 % (the paper's NS at 5 %)
    e = np.array([100.0] * 9 + [130.0] * 6)
    d = np.full(15, 2.0)
    assert robustness_pct(e, d, 100.0, 2.0) == pytest.approx(60.0)
    assert spread_std([1.0, 2.0, 3.0, 4.0]) == pytest.approx(1.2909944487358056)
    assert spread_std([1.0, 2.0, 3.0, 4.0], ddof=0) == pytest.approx(1.118033988749895)
    assert math.isnan(spread_std([1.0]))
    s = robustness_summary(e, d, 100.0, 2.0)
    assert s["robust_pct"] == pytest.approx(60.0) and s["n_runs"] == 15
    assert s["ener_dev_mean_kwh"] == pytest.approx(12.0) and s["disc_std_pp"] == 0.0


# --------------------------------------------------------------------------------------------
# run KPIs

@pytest.fixture
def two_day_run(make_run):
    """2 rooms, 6-h ticks, 2 days (values in the comments are the hand computation)."""
    r1 = [22.0, 24.0, 20.5, 22.0, 22.0, 23.005, 23.5, 22.0]
    o1 = [0, 1, 1, 1, 1, 1, 1, 0]
    r2 = [22.0] * 8
    o2 = [0, 0, 0, 0, 1, 1, 0, 0]
    return make_run(np.column_stack([r1, r2]), np.column_stack([o1, o2]), np.arange(1.0, 9.0), tick_s=21600)


def test_compute_kpis_by_hand(two_day_run):
    k = compute_kpis(two_day_run)
    assert k["ener_tot_kwh"] == pytest.approx(216.0)          # (1+...+8) kW * 6 h
    assert k["ener_heat_kwh"] == pytest.approx(216.0) and k["ener_cool_kwh"] == 0.0
    assert k["n_days"] == 2.0 and k["ener_per_day_kwh"] == pytest.approx(108.0)
    assert k["day0_ener_tot_kwh"] == pytest.approx(60.0) and k["day1_ener_tot_kwh"] == pytest.approx(156.0)
    # r1: 6 occupied, misses 24 (1 K), 20.5 (0.5 K), 23.005 (0.005 K), 23.5 (0.5 K)
    assert k["disc_pct_r1"] == pytest.approx(400 / 6) and k["disc_pct_r1_tol001"] == pytest.approx(50.0)
    assert k["disc_pct_r2"] == 0.0 and k["disc_pct_r2_tol001"] == 0.0
    assert k["disc_pct_pooled"] == pytest.approx(50.0) and k["disc_pct_pooled_tol001"] == pytest.approx(37.5)
    assert k["day0_disc_pct_pooled"] == pytest.approx(200 / 3) and k["day0_disc_pct_pooled_tol001"] == pytest.approx(200 / 3)
    assert k["day1_disc_pct_pooled"] == pytest.approx(40.0) and k["day1_disc_pct_pooled_tol001"] == pytest.approx(20.0)
    assert k["occ_samples_pooled"] == 8 and k["occ_samples_r1"] == 6 and k["occ_samples_r2"] == 2
    assert k["tdis_r1_kh"] == pytest.approx(2.005 * 6) and k["tdis_r2_kh"] == 0.0
    assert k["tdis_kh"] == pytest.approx(2.005 * 3)
    assert k["day0_tdis_kh"] == pytest.approx(4.5) and k["day1_tdis_kh"] == pytest.approx(0.505 * 3)
    assert k["disc_max_k"] == pytest.approx(1.0)


def test_stable_keys_of_a_one_day_run(make_run):
    run = make_run(np.full((4, 2), 22.0), np.zeros((4, 2)), np.ones(4), tick_s=21600, room_ids=["room1", "room2"])
    k = compute_kpis(run)
    assert list(k) == [
        "ener_tot_kwh", "ener_heat_kwh", "ener_cool_kwh", "ener_fan_kwh", "ener_spot_kwh", "n_days",
        "ener_per_day_kwh", "disc_pct_pooled", "disc_pct_pooled_tol001",
        "disc_pct_room1", "disc_pct_room1_tol001", "disc_pct_room2", "disc_pct_room2_tol001",
        "occ_samples_pooled", "occ_samples_room1", "occ_samples_room2",
        "tdis_kh", "tdis_room1_kh", "tdis_room2_kh", "disc_max_k", "lim_viol_kh", "lim_viol_max_k",
        "ctrl_wallclock_guard_n",
    ]
    assert all(isinstance(v, float) for v in k.values())
    # nobody there: discomfort NaN with a reason, degree-hours 0
    assert math.isnan(k["disc_pct_pooled"]) and k["tdis_kh"] == 0.0
    notes = KpiAccumulator.for_run(run).update(run).notes()
    assert notes["disc_pct_pooled"] == "no occupied sample" and notes["disc_max_k"] == "no occupied sample"
    assert kpi_unit("ener_tot_kwh") == "kWh" and kpi_unit("day3_disc_pct_pooled") == "%"
    assert kpi_unit("tdis_kh") == "K h/room" and kpi_unit("tdis_room1_kh") == "K h"
    assert kpi_unit("ener_per_day_kwh") == "kWh/day" and kpi_unit("occ_samples_room2") == "samples"
    assert tolerance_suffix(0.0) == "" and tolerance_suffix(0.01) == "_tol001"
    with pytest.raises(ValueError):
        tolerance_suffix(0.005)


def test_warmup_days_are_not_evaluated(make_run, two_day_run):
    run = two_day_run
    run.metadata = {"run": {"warmup_days": 1}}
    k = compute_kpis(run)
    assert k["ener_tot_kwh"] == pytest.approx(156.0) and k["disc_pct_pooled"] == pytest.approx(40.0)
    assert not any(key.startswith("day") for key in k)   # one evaluated day: no per-day keys
    assert compute_kpis(run, warmup_days=0)["ener_tot_kwh"] == pytest.approx(216.0)


def test_room_ids_must_be_key_safe(make_run):
    with pytest.raises(ValueError, match="cannot be used in KPI keys"):
        compute_kpis(make_run([22.0], [1], [1.0], room_ids=["room 1"]))
    with pytest.raises(ValueError, match="cannot be used in KPI keys"):
        compute_kpis(make_run([22.0], [1], [1.0], room_ids=["pooled"]))


# --------------------------------------------------------------------------------------------
# incremental == batch

@pytest.fixture
def random_run(make_run):
    rng = np.random.default_rng(2018)
    n, nr = 3 * 2880, 3
    t = 22.0 + 1.5 * np.sin(np.arange(n)[:, None] / 300.0 + np.arange(nr)) + 0.3 * rng.standard_normal((n, nr))
    occ = (rng.random((n // 40, nr)) < 0.5).repeat(40, axis=0).astype(np.uint8)
    fan = np.where(rng.random((n, nr)) < 0.2, rng.random((n, nr)), 0.0)
    heat, cool = rng.random(n) * 5, rng.random(n) * 3
    fan_kw, spot = rng.random(n) * 0.1, rng.random(n)
    p = heat + cool + fan_kw + spot
    return make_run(t, occ, p, fan=fan, breakdown=(heat, cool, fan_kw, spot))


def _same(a: dict, b: dict) -> None:
    """Bit-identical: same keys in the same order, same floats (NaN where NaN)."""
    assert list(a) == list(b)
    for key in a:
        if math.isnan(a[key]):
            assert math.isnan(b[key]), key
        else:
            assert b[key] == a[key], key


def test_incremental_equals_batch_over_10_slices(random_run):
    run = random_run
    batch = compute_kpis(run)
    cuts = [0, 1, 977, 2880, 2881, 4000, 5759, 5760, 7000, 8639, run.n_ticks]  # 10 slices, across day ends
    acc = KpiAccumulator.for_run(run)
    for a, b in zip(cuts[:-1], cuts[1:]):
        acc.update(slice_run(run, a, b))
    _same(batch, acc.result())
    assert "day2_ener_tot_kwh" in batch


def test_batch_equals_the_pure_functions(random_run):
    run = random_run
    k = compute_kpis(run)
    pmv = pmv_series(run.t_oc_c, run.fan_speed_m_s)
    assert k["ener_tot_kwh"] == pytest.approx(energy_kwh(run.power_kw, 30), rel=1e-12)
    assert k["ener_spot_kwh"] == pytest.approx(energy_kwh(run.spot_heater_kw, 30), rel=1e-12)
    np.testing.assert_allclose([k[f"day{d}_ener_tot_kwh"] for d in range(3)],
                               daily_energy_kwh(run.power_kw, 30, 2880), rtol=1e-12)
    assert k["disc_pct_pooled"] == pytest.approx(discomfort_pct(pmv, run.occupied, run.pmv_low, run.pmv_high))
    assert k["disc_pct_pooled_tol001"] == pytest.approx(
        discomfort_pct(pmv, run.occupied, run.pmv_low, run.pmv_high, tolerance_k=0.01))
    per_room = discomfort_pct(pmv, run.occupied, run.pmv_low, run.pmv_high, axis=0)
    np.testing.assert_allclose([k[f"disc_pct_r{i + 1}"] for i in range(3)], per_room)
    dh = discomfort_degree_hours(pmv, run.occupied, run.pmv_low, run.pmv_high, 30, axis=0)
    np.testing.assert_allclose([k[f"tdis_r{i + 1}_kh"] for i in range(3)], dh, rtol=1e-12)
    assert k["tdis_kh"] == pytest.approx(dh.mean(), rel=1e-12)
    assert 0.0 < k["disc_pct_pooled_tol001"] < k["disc_pct_pooled"] < 100.0


def test_slices_must_be_consecutive(random_run):
    acc = KpiAccumulator.for_run(random_run)
    acc.update(slice_run(random_run, 0, 100))
    with pytest.raises(ValueError, match="expected 3000"):
        acc.update(slice_run(random_run, 101, 200))
    with pytest.raises(ValueError, match="expected 3000"):
        acc.update(slice_run(random_run, 50, 200))


def test_incremental_equals_batch_for_any_slicing(random_run):
    """Sums run over aligned chunks, so cutting a run anywhere changes no bit (BOPTEST's
    test_iterative_call asks for equality within rounding; we get equality)."""
    run = random_run
    batch = compute_kpis(run)
    rng = np.random.default_rng(5)
    for _ in range(3):
        cuts = np.unique(np.concatenate([[0, run.n_ticks], rng.integers(1, run.n_ticks, 25)]))
        acc = KpiAccumulator.for_run(run)
        for a, b in zip(cuts[:-1], cuts[1:]):
            acc.update(slice_run(run, int(a), int(b)))
            acc.result()   # reading mid-run must not disturb the sums
        _same(batch, acc.result())


def test_room_limit_violation_by_hand(make_run):
    # one room, 4 ticks of 6 h; limits 18..28 degC; t_un equals t_oc in this fixture
    run = make_run([17.0, 18.0, 28.5, 22.0], [0, 0, 0, 0], [1.0, 1.0, 1.0, 1.0], tick_s=21600)
    k = compute_kpis(run)
    assert k["lim_viol_kh"] == pytest.approx(1.0 * 6 + 0.5 * 6)    # 1 K for 6 h, then 0.5 K for 6 h
    assert k["lim_viol_max_k"] == pytest.approx(1.0)
    acc = KpiAccumulator.for_run(run, room_limits_c=(16.0, 30.0))
    assert acc.update(run).result()["lim_viol_kh"] == 0.0


def test_units_come_from_the_declarations():
    from thermalsim.metrics.registry import RUN_KPIS, kpi_spec
    assert kpi_unit("lim_viol_kh") == "K h/room" and kpi_unit("disc_pct_iso_room3") == "%"
    assert kpi_unit("day2_tdis_kh") == "K h/room" and kpi_unit("day1_disc_pct_pooled_tol001") == "%"
    assert kpi_unit("not_a_kpi_kwh") == ""        # no guessing from the name
    assert kpi_spec("disc_pct_pooled").key == "disc_pct_pooled{tol}"
    with pytest.raises(KeyError, match="not a declared KPI"):
        kpi_spec("day1_ener_heat_kwh")             # declared, but not per day
    assert all(s.unit and s.description and s.equation for s in RUN_KPIS)
    assert len({s.key for s in RUN_KPIS}) == len(RUN_KPIS)


def test_wallclock_guard_commands_flag_the_run_in_batch_and_in_slices(random_run):
    """A command decided by a wall-clock safety net is counted (ctrl_wallclock_guard_n), once per command."""
    from dataclasses import replace

    from thermalsim.metrics.kpis import wallclock_guard_commands
    status = [(k, "ok", 0.0) for k in range(0, random_run.n_ticks, 20)]
    status[3] = (60, "wallclock-guard", 0.0)
    status[200] = (4000, "wallclock-guard", 0.0)
    run = replace(random_run, controller_status=status)
    assert wallclock_guard_commands(status, 0, 59) == 0 and wallclock_guard_commands(status, 60, 4000) == 2
    assert compute_kpis(run)["ctrl_wallclock_guard_n"] == 2.0
    assert compute_kpis(random_run)["ctrl_wallclock_guard_n"] == 0.0
    acc = KpiAccumulator.for_run(run)
    for a, b in ((0, 61), (61, 3999), (3999, run.n_ticks)):
        acc.update(slice_run(run, a, b))
    assert acc.result()["ctrl_wallclock_guard_n"] == 2.0
    assert kpi_unit("ctrl_wallclock_guard_n") == "commands"
