"""Error injection, the injector core and the AR(1) weather forecast error."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from thermalsim.occupancy.injection import (
    NoCandidateError,
    candidates,
    inject,
    patterns,
    reference_index,
)
from thermalsim.occupancy.injector import (
    OccupancyInjector,
    build_assignment,
    eligible_actuals,
)
from thermalsim.occupancy.pool import OccupancyPool
from thermalsim.occupancy.strings import SAMPLES_PER_DAY, OccupancyDay
from thermalsim.weather.forecast_error import (
    TEMPERATURE_FORECAST_ERROR_PARAMETERS,
    apply_forecast_error,
    forecast_error_rng,
    temperature_forecast_error,
)

L = SAMPLES_PER_DAY


def ones_prefix(k: int) -> np.ndarray:
    b = np.zeros(L, dtype=np.uint8)
    b[:k] = 1
    return b


def test_candidates_hand_computed():
    # Distances k/2880 from an all-zero actual: 5 % ± 1 pp is 115.2..172.8 samples.
    ks = [0, 100, 115, 116, 144, 160, 172, 173, 288]
    row = np.array(ks) / L
    assert candidates(row, 5.0, 1.0).tolist() == [3, 4, 5, 6]
    assert candidates(row, 10.0, 0.0).tolist() == [8]  # exactly 288 of 2880
    assert candidates(row, 5.0, 1.0, exclude=[4]).tolist() == [3, 5, 6]


def random_pool(n: int, seed: int) -> np.ndarray:
    """Strings around a common day: base schedule with random flips of varying amount."""
    rng = np.random.default_rng(seed)
    base = np.zeros(L, dtype=np.uint8)
    base[1080:2160] = 1
    flips = rng.random((n, L)) < rng.uniform(0, 0.25, (n, 1))
    return (base[None, :] ^ flips).astype(np.uint8)


def test_inject_hits_target_within_tolerance():
    pool = random_pool(600, 1)
    actual = pool[10]
    assert reference_index(actual, pool) == (10, 0.0)
    rng = np.random.default_rng(0)
    for e in (5, 10, 15, 20):
        inj = inject(actual, pool, e, rng)
        assert abs(inj.achieved_error_pct - e) <= 1.0
        assert inj.pool_index != 10 and inj.reference_index == 10
        assert np.array_equal(inj.bits, pool[inj.pool_index])
    zero = inject(actual, pool, 0, rng)
    assert np.array_equal(zero.bits, actual) and zero.achieved_error_pct == 0.0


def test_reference_is_nearest_when_actual_not_in_pool():
    pool = np.stack([ones_prefix(0), ones_prefix(300), ones_prefix(700)])
    actual = ones_prefix(290)
    assert reference_index(actual, pool) == (1, pytest.approx(10 / L))
    inj = inject(actual, pool, 10.4, np.random.default_rng(0), tolerance_pct=0.1)
    # only pool[0] is 10.4 ± 0.1 % from the reference (300/2880 = 10.42 %; pool[2] is
    # 400/2880 = 13.9 %); it is 290/2880 = 10.07 % from the actual.
    assert inj.pool_index == 0 and inj.achieved_error_pct == pytest.approx(100 * 290 / L)


def test_patterns_distinct_and_reproducible():
    pool = random_pool(800, 2)
    actual = pool[3]
    a = patterns(actual, pool, 10, seed=42, day=4, room="r2")
    b = patterns(actual, pool, 10, seed=42, day=4, room="r2")
    idx = [p.pool_index for p in a]
    assert len(a) == 15 and len(set(idx)) == 15
    assert idx == [p.pool_index for p in b]
    # Order independence: pattern 7 alone is the same pick.
    (only7,) = patterns(actual, pool, 10, seed=42, day=4, room="r2", pattern_indices=[7])
    assert only7.pool_index == idx[7]
    assert all(abs(p.achieved_error_pct - 10) <= 1 for p in a)
    other = patterns(actual, pool, 10, seed=43, day=4, room="r2")
    assert [p.pool_index for p in other] != idx


def test_patterns_too_few_candidates():
    pool = np.stack([ones_prefix(k) for k in (0, 144, 150, 1000)])
    with pytest.raises(NoCandidateError) as info:
        patterns(pool[0], pool, 5, seed=1)
    assert info.value.n_candidates == 2 and info.value.needed == 15
    assert "2 pool string(s) at 5 % ± 1 pp" in str(info.value)
    rep = patterns(pool[0], pool, 5, seed=1, replace=True)
    assert len(rep) == 15 and {p.pool_index for p in rep} <= {1, 2}


def make_pool(n_gen: int = 400) -> OccupancyPool:
    bits = random_pool(n_gen, 5)
    days = [
        OccupancyDay(f"real{i}", dt.date(2020, 1, 6) + dt.timedelta(days=i), bits[i], "test", False, 1.0)
        for i in range(5)
    ]
    days += [
        OccupancyDay("gen", dt.date(2001, 1, 1), bits[i], "generated:test", True, 1.0)
        for i in range(5, n_gen)
    ]
    return OccupancyPool.from_days(days)


def test_build_assignment_deterministic_and_consistent():
    pool = make_pool()
    rooms = ["r3", "r1", "r2"]
    act = eligible_actuals(pool)
    assert act.size > 0
    a = build_assignment(pool, rooms, 3, 10, 4, seed=9, actual_indices=act)
    b = build_assignment(pool, list(reversed(rooms)), 3, 10, 4, seed=9, actual_indices=act)
    z = build_assignment(pool, rooms, 3, 0, 0, seed=9, actual_indices=act)
    for r in rooms:
        assert a.actual[r].shape == ((3 + 1) * L,)
        assert np.array_equal(a.actual[r], b.actual[r]) and np.array_equal(a.predicted[r], b.predicted[r])
        assert np.array_equal(a.actual[r], z.actual[r])  # same actual at every error level
        assert np.array_equal(z.predicted[r], z.actual[r])  # 0 % = perfect prediction
    assert a.picks == b.picks and len(a.picks) == 4 * 3
    assert all(abs(p.achieved_error_pct - 10) <= 1 for p in a.picks)
    assert all(p.actual_index in set(act.tolist()) for p in a.picks)
    c = build_assignment(pool, rooms, 3, 10, 5, seed=9, actual_indices=act)
    assert [p.predicted_index for p in c.picks] != [p.predicted_index for p in a.picks]


def test_injector_actual_and_forecast():
    actual = np.zeros(2 * L, dtype=np.uint8)
    actual[100] = 1
    pred = np.zeros(2 * L, dtype=np.uint8)
    pred[45] = 1            # interval 2 (ticks 40..59)
    pred[L + 19] = 1        # interval 144 + 0
    inj = OccupancyInjector({"a": actual}, {"a": pred})
    assert inj.actual_at(100) == {"a": 1} and inj.actual_at(99) == {"a": 0}
    f = inj.forecast_at(0)["a"]
    assert f.shape == (144,) and np.flatnonzero(f).tolist() == [2]
    f = inj.forecast_at(40, horizon_steps=144)["a"]
    assert np.flatnonzero(f).tolist() == [0, 142]
    with pytest.raises(ValueError, match="multiple of 20"):
        inj.forecast_at(30)
    with pytest.raises(ValueError, match="past|needs ticks"):
        inj.forecast_at(L + 20)  # 24 h from 00:10 of day 1 runs past the 2 days
    with pytest.raises(IndexError):
        inj.actual_at(2 * L)


# --------------------------------------------------------------- AR(1) weather error


def test_ar1_none_is_zero_and_params_copied():
    assert np.array_equal(temperature_forecast_error(25, "none", np.random.default_rng(0)), np.zeros(25))
    f = np.linspace(-5, 5, 144)
    assert np.array_equal(apply_forecast_error(f, "none", np.random.default_rng(0), step_s=600), f)
    # BOPTEST forecast_uncertainty_params.json, "temperature"
    assert TEMPERATURE_FORECAST_ERROR_PARAMETERS["high"] == {
        "F0": -0.58, "K0": 1.5, "F": 0.95, "K": 0.7, "mu": -0.015
    }
    with pytest.raises(ValueError, match="unknown"):
        temperature_forecast_error(5, "extreme", np.random.default_rng(0))


def test_ar1_recursion_and_seed():
    p = TEMPERATURE_FORECAST_ERROR_PARAMETERS["medium"]
    e = temperature_forecast_error(4, "medium", np.random.default_rng(5))
    z = np.random.default_rng(5).standard_normal(4)
    expected = [p["F0"] + p["K0"] * z[0]]
    for i in range(1, 4):
        expected.append(p["F"] * expected[-1] + p["mu"] + p["K"] * z[i])
    np.testing.assert_allclose(e, expected, rtol=1e-12)
    a = apply_forecast_error(np.zeros(144), "low", forecast_error_rng(3, 7200 + 600), step_s=600)
    b = apply_forecast_error(np.zeros(144), "low", forecast_error_rng(3, 7200 + 3000), step_s=600)
    c = apply_forecast_error(np.zeros(144), "low", forecast_error_rng(3, 3600 * 3), step_s=600)
    assert np.array_equal(a, b) and not np.array_equal(a, c)  # held within the hour
    # Hourly points of the interpolated error are the AR(1) values themselves.
    e = temperature_forecast_error(26, "low", forecast_error_rng(3, 7200))
    np.testing.assert_allclose(a[::6], -e[:24], rtol=1e-12)


def test_ar1_std_grows_with_level():
    sd = {}
    for level in ("low", "medium", "high"):
        draws = np.stack([temperature_forecast_error(25, level, np.random.default_rng(s)) for s in range(1500)])
        sd[level] = draws.std(axis=0)
        assert sd[level][24] > sd[level][0]  # grows with lead time
    # At 24 h: ~1.0, 1.6, 2.2 K (stationary-ish AR(1)); Monte Carlo error ~2 % at n=1500.
    assert sd["low"][24] < sd["medium"][24] < sd["high"][24]
    assert sd["low"][0] == pytest.approx(0.6, rel=0.1) and sd["high"][0] == pytest.approx(1.5, rel=0.1)


def test_ar1_horizon_limit():
    with pytest.raises(ValueError, match="48 h"):
        apply_forecast_error(np.zeros(49 * 6 + 1), "low", np.random.default_rng(0), step_s=600)


def test_patterns_with_the_actual_pool_index_pick_what_the_full_comparison_picks():
    """``actual_index`` (the assignment knows where it drew the actual string) reads the
    reference from the error matrix instead of comparing with every pool string: the same
    reference (the first of equal strings), distances, picks and errors - also for a string
    with duplicates earlier in the pool, and an index that does not hold the string is ignored."""
    from thermalsim.occupancy.error_matrix import hamming_matrix

    base = random_pool(200, 7)
    pool = np.concatenate([base, base[[12, 30, 30]]])          # rows 200-202 repeat rows 12 and 30
    pool.setflags(write=False)
    matrix = hamming_matrix(pool)
    picked = 0
    for i in (0, 12, 30, 200, 201, 202, 45):
        for error in (0, 15, 20, 25):
            full = _outcome(pool[i], pool, error, matrix=matrix)
            known = _outcome(pool[i], pool, error, matrix=matrix, actual_index=i)
            if isinstance(full, str):                # too few candidates: the same error either way
                assert known == full
            else:
                assert _same_injections(known, full), (i, error)
                picked += 1
    assert picked >= 20               # most (string, level) pairs have candidates
    assert patterns(pool[201], pool, 0, 1, seed=5, matrix=matrix, actual_index=201)[0].reference_index == 30
    wrong = _outcome(pool[3], pool, 0, matrix=matrix, actual_index=4)
    assert _same_injections(wrong, _outcome(pool[3], pool, 0, matrix=matrix))


def _outcome(actual, pool, error, **kwargs):
    try:
        return patterns(actual, pool, error, 3, seed=5, day=1, room="r1", tolerance_pct=4, **kwargs)
    except NoCandidateError as exc:
        return str(exc)


def _same_injections(a, b) -> bool:
    fields = ("pool_index", "reference_index", "reference_distance_pct", "target_error_pct", "achieved_error_pct",
              "distance_to_reference_pct")
    return len(a) == len(b) and all(np.array_equal(x.bits, y.bits) and all(getattr(x, f) == getattr(y, f)
                                                                             for f in fields) for x, y in zip(a, b))
