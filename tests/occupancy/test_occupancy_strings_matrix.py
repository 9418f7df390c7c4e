"""Occupancy strings, the 10-minute rule, resampling and the error matrix."""

from __future__ import annotations

import datetime as dt
import warnings

import numpy as np
import pytest

from thermalsim.occupancy.error_matrix import (
    HAS_BITWISE_COUNT,
    cached_hamming_matrix,
    content_key,
    hamming_counts_matrix,
    hamming_matrix,
    hamming_to_all,
)
from thermalsim.occupancy.strings import (
    SAMPLES_PER_DAY,
    OccupancyDay,
    forecast_10min,
    from_string,
    gap_ranges,
    resample_to_slots,
    to_string,
)


def naive_hamming(bits: np.ndarray) -> np.ndarray:
    n, length = bits.shape
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = sum(int(a) != int(b) for a, b in zip(bits[i], bits[j])) / length
    return out


# ------------------------------------------------------------------ 10-minute rule


def test_forecast_10min_hand_made():
    # Three 10-min intervals: all zero; one occupied sample at the very end; all ones.
    s = "0" * 20 + "0" * 19 + "1" + "1" * 20
    assert forecast_10min(from_string(s)).tolist() == [0, 1, 1]
    # A single occupied sample at the start of an interval marks it occupied.
    s = "1" + "0" * 39
    assert forecast_10min(from_string(s)).tolist() == [1, 0]


def test_forecast_10min_shapes_and_multiday():
    day = np.zeros(SAMPLES_PER_DAY, dtype=np.uint8)
    day[20 * 54 + 7] = 1  # 09:03:30 -> interval 54 (09:00-09:10)
    f = forecast_10min(day)
    assert f.shape == (144,) and f.dtype == np.uint8
    assert np.flatnonzero(f).tolist() == [54]
    two = np.stack([day, np.ones_like(day)])
    assert forecast_10min(two).shape == (2, 144)
    assert forecast_10min(two)[1].all()
    seq = np.concatenate([day, day, day[:40]])  # multi-day sequence, length multiple of 20
    assert np.flatnonzero(forecast_10min(seq)).tolist() == [54, 144 + 54]
    with pytest.raises(ValueError, match="multiple of 20"):
        forecast_10min(np.zeros(30, dtype=np.uint8))


def test_string_round_trip_and_validation():
    s = "0110" * 5
    assert to_string(from_string(s)) == s
    with pytest.raises(ValueError, match="position 2"):
        from_string("01x1")
    with pytest.raises(ValueError):
        OccupancyDay("a", dt.date(2020, 1, 1), np.full(SAMPLES_PER_DAY, 2), "x", False, 1.0)
    with pytest.raises(ValueError, match="shape"):
        OccupancyDay("a", dt.date(2020, 1, 1), np.zeros(10), "x", False, 1.0)


# ------------------------------------------------------------------------ resampling


def test_resample_coarse_is_repeated_and_fine_is_any():
    # 1-min readings at 0, 60, 120 s: each fills two 30-s slots (sample-and-hold).
    bits, obs = resample_to_slots(np.array([0.0, 60.0, 120.0]), np.array([1, 0, 1]), 6)
    assert bits.tolist() == [1, 1, 0, 0, 1, 1] and obs.all()
    # 10-s readings: a slot is occupied if any reading inside it is.
    t = np.arange(0, 90, 10.0)
    v = np.array([0, 0, 1, 0, 0, 0, 0, 0, 0])
    bits, obs = resample_to_slots(t, v, 3)
    assert bits.tolist() == [1, 0, 0] and obs.all()


def test_resample_gaps_short_held_long_reported():
    # Readings 60 s apart, then a 5-min gap (held), then a 20-min gap (reported).
    t = np.array([0.0, 60.0, 360.0, 1560.0])
    v = np.array([1, 1, 0, 1])
    bits, obs = resample_to_slots(t, v, 60, max_gap_s=600)
    assert bits[:12].tolist() == [1] * 12  # 60..360 s held from the 60-s reading
    # reading at 360 holds one nominal period (median spacing 300 s) before the long gap
    assert obs[12:22].all() and not obs[22:52].any() and obs[52:54].all()
    assert gap_ranges(obs[:54]) == ((660, 1560),)


# ----------------------------------------------------------------------- error matrix


@pytest.mark.parametrize("n,length", [(1, 7), (5, 13), (17, 64), (40, 100), (33, 2880)])
def test_hamming_matrix_equals_naive(n: int, length: int):
    rng = np.random.default_rng(n * 1000 + length)
    bits = (rng.random((n, length)) < rng.random((n, 1))).astype(np.uint8)
    expected = naive_hamming(bits)
    got = hamming_matrix(bits, block_rows=4, block_cols=8)
    assert got.dtype == np.float32 and got.shape == (n, n)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-7)
    counts = hamming_counts_matrix(bits, block_rows=3, block_cols=5, popcount="lut")
    np.testing.assert_array_equal(counts, np.rint(expected * length).astype(int))
    if HAS_BITWISE_COUNT:
        counts2 = hamming_counts_matrix(bits, popcount="bitwise_count")
        np.testing.assert_array_equal(counts, counts2)
    np.testing.assert_allclose(hamming_to_all(bits[0], bits), expected[0], atol=1e-12)


def test_hamming_hand_computed():
    bits = np.array([from_string("0000000000"), from_string("1100000001"), from_string("1111111111")])
    np.testing.assert_allclose(
        hamming_matrix(bits), [[0, 0.3, 1.0], [0.3, 0, 0.7], [1.0, 0.7, 0]], atol=1e-7
    )


def test_cache_hit_is_verified(tmp_path):
    rng = np.random.default_rng(3)
    bits = (rng.random((20, 2880)) < 0.3).astype(np.uint8)
    m1 = cached_hamming_matrix(bits, tmp_path)
    key = content_key(bits)
    npy = tmp_path / f"hamming-{key}.npy"
    assert npy.exists() and (tmp_path / f"hamming-{key}.json").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m2 = cached_hamming_matrix(bits, tmp_path)  # clean hit: no warning
    np.testing.assert_array_equal(m1, m2)
    # Corrupt the stored matrix: the hit must be rejected and rebuilt.
    bad = m1.copy()
    bad[0, 1] = bad[1, 0] = 0.5
    np.save(npy, bad)
    with pytest.warns(RuntimeWarning, match="SHA-256"):
        m3 = cached_hamming_matrix(bits, tmp_path)
    np.testing.assert_array_equal(m3, m1)
    # Different strings -> different key.
    bits2 = bits.copy()
    bits2[0, 0] ^= 1
    assert content_key(bits2) != key
