"""Page et al. (2008) generator: hand-computed transitions and calibration to real data."""

from __future__ import annotations

import numpy as np
import pytest

from thermalsim.occupancy.datasets import load_uci
from thermalsim.occupancy.generator import (
    compare_statistics,
    day_statistics,
    fit_page_model,
    page_transition_probabilities,
)
from thermalsim.occupancy.pool import select_days
from thermalsim.occupancy.strings import from_string


def test_transition_probabilities_hand_computed():
    # P = 0.5 -> 0.5. mu = 1 (k = 0): memoryless, T01 = T11 = P(t+1).
    t01, t11 = page_transition_probabilities(np.array([0.5, 0.5]), 1.0)
    assert t01[0] == pytest.approx(0.5) and t11[0] == pytest.approx(0.5)
    # mu = 3 (k = 0.5): T01 = 0.5 + 0.5*0.5 = 0.75; Page's T11 = (0.5-1)/0.5*(0.75) + 1 = 0.25.
    t01, t11 = page_transition_probabilities(np.array([0.5, 0.5]), 3.0)
    assert t01[0] == pytest.approx(0.75) and t11[0] == pytest.approx(0.25)
    # P 0.2 -> 0.9 with mu = 19 (k = 0.9): T01 would be 1.08, so k is clipped to
    # (1 - 0.9)/0.2 = 0.5: T01 = 1.0, T11 = 0.9 - 0.8*0.5 = 0.5; marginal 0.2*0.5 + 0.8 = 0.9.
    t01, t11 = page_transition_probabilities(np.array([0.2, 0.9]), 19.0)
    assert t01[0] == pytest.approx(1.0) and t11[0] == pytest.approx(0.5)
    assert 0.2 * t11[0] + 0.8 * t01[0] == pytest.approx(0.9)


def test_day_statistics_hand_made():
    s = "0" * 4 + "11" + "000" + "1" + "0" + "111" + "0" * 6  # 20 samples
    bits = np.zeros((2, 20), dtype=np.uint8)
    bits[0] = from_string(s)
    st = day_statistics(bits)
    assert st["arrival_h"][0] == pytest.approx(4 * 30 / 3600)
    assert st["departure_h"][0] == pytest.approx(14 * 30 / 3600)
    assert st["occupied_fraction"][0] == pytest.approx(6 / 20)
    assert st["absences"][0] == 2
    assert np.isnan(st["arrival_h"][1]) and st["absences"][1] == 0
    assert day_statistics(bits, min_absence_s=90)["absences"][0] == 1  # only the 3-slot run


@pytest.fixture(scope="module")
def uci_weekdays():
    return select_days(load_uci(), min_occupied_fraction=1e-9).kept


def test_generate_is_deterministic_and_labelled(uci_weekdays):
    model = fit_page_model(uci_weekdays)
    a = model.generate(50, np.random.default_rng(7), "g")
    b = model.generate(50, np.random.default_rng(7), "g")
    assert all(np.array_equal(x.bits, y.bits) for x, y in zip(a, b))
    assert all(d.generated and d.is_weekday for d in a)
    assert a[0].source.startswith("generated:page2008 calibrated on uci-occupancy-detection/")
    assert a[0].source.endswith("seed=7")
    assert model.expected_changes_per_day() == pytest.approx(model.observed_changes_per_day, rel=1e-9)


def test_generated_marginal_follows_profile(uci_weekdays):
    model = fit_page_model(uci_weekdays)
    days = model.generate(4000, np.random.default_rng(1))
    mean = np.stack([d.bits for d in days]).mean(axis=0)
    # Binomial standard error <= sqrt(0.25/4000) = 0.0079; 5 sigma bound per slot.
    assert np.max(np.abs(mean - model.profile)) < 0.04


@pytest.mark.parametrize("mode", ["pooled", "per_day"])
def test_generated_statistics_close_to_real(uci_weekdays, mode):
    model = fit_page_model(uci_weekdays, mode=mode)
    gen = model.generate(3000, np.random.default_rng(11))
    st = compare_statistics(uci_weekdays, gen)
    # Occupied fraction and changes per day are matched by construction (profile mean,
    # mu by moment matching): within 0.02 (~30 min/day) and 15 % (absences ~ changes/2 - 1).
    assert abs(st["occupied_fraction"]["generated_mean"] - st["occupied_fraction"]["real_mean"]) < 0.02
    assert st["absences"]["generated_mean"] == pytest.approx(st["absences"]["real_mean"], rel=0.15)
    # Arrival and departure are not fitted. Loose bound: the generated mean lies within
    # one real day-to-day standard deviation of the real mean (8 real days: the real mean
    # itself is uncertain by std/sqrt(8) ~ 0.35 std).
    for metric in ("arrival_h", "departure_h"):
        row = st[metric]
        assert abs(row["generated_mean"] - row["real_mean"]) < row["real_std"], metric
    if mode == "per_day":
        # Per-day profiles keep the day-to-day spread of the occupied fraction (±35 %);
        # the pooled profile cannot (measured 0.03 vs 0.08, docs/occupancy.md).
        real_sd = st["occupied_fraction"]["real_std"]
        assert st["occupied_fraction"]["generated_std"] == pytest.approx(real_sd, rel=0.35)


def test_fit_rejects_partial_days():
    partial = [d for d in load_uci(partial_days=True) if d.observed_fraction < 1]
    with pytest.raises(ValueError, match="observed fraction"):
        fit_page_model(partial)
