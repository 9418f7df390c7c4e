"""The scenario's [occupancy] keys decide the pool: pool, pool_generated, pool_seed, replace,
hold_time_min, weekdays_only, holidays - and the default pool's statistics are office-like."""
from __future__ import annotations

import datetime as dt
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from thermalsim.occupancy.generator import day_statistics
from thermalsim.occupancy.injection import NoCandidateError
from thermalsim.occupancy.pool import DEFAULT_HOLD_TIME_S, bundled_sources, build_default_pool
from thermalsim.occupancy.setup import candidate_report, scenario_assignment, scenario_pool, source_days
from thermalsim.scenario import scenario_from_text

EXAMPLES = Path(str(resources.files("thermalsim") / "data" / "examples" / "own-occupancy"))
BASE = """
[run]
name = "pool"
start_date = 2016-01-15
season = "winter"
seed = 3
[weather]
source = "kitchener-waterloo-2016-01"
[controller]
kind = "schedule"
[occupancy]
"""


def sc(occupancy: str, source: str = "synthetic-presence-5min.csv"):
    text = BASE + f'source = "{EXAMPLES / source}"\n' + occupancy
    return scenario_from_text(text, EXAMPLES / "t.toml")


def test_pool_generated_is_used_for_a_csv_source_and_labelled():
    p = scenario_pool(sc("pool_generated = 300\npool_seed = 11\n"))
    assert p.n_generated == 300 and p.n_real == 28
    gen = [d for d in p.pool.days if d.generated]
    assert all(d.source == "generated:page2008-perday calibrated on synthetic-presence-5min.csv seed=11 spawn_key=(0,)"
               for d in gen)
    again = scenario_pool(sc("pool_generated = 300\npool_seed = 11\n"))
    np.testing.assert_array_equal(p.pool.bits, again.pool.bits)            # deterministic
    other = scenario_pool(sc("pool_generated = 300\npool_seed = 12\n"))
    assert not np.array_equal(p.pool.bits[28:], other.pool.bits[28:])


def test_pool_real_holds_only_the_sources_strings():
    p = scenario_pool(sc('pool = "real"\n'))
    assert p.n_generated == 0 and p.n_real == 28
    with pytest.raises(Exception, match="pool_generated"):
        sc('pool = "real"\npool_generated = 100\n')                         # contradictory: refused


def test_replace_allows_repeated_picks_when_candidates_are_few():
    # only the file's 28 strings, 10 +/- 2 %: every string has 1..18 candidates, few have 15
    strict = sc('pool = "real"\nerror_pct = 10.0\ntolerance_pct = 2.0\n')
    pool = scenario_pool(strict)
    with pytest.raises(NoCandidateError, match="occupancy.replace = true"):
        scenario_assignment(strict, pool)
    loose = sc('pool = "real"\nerror_pct = 10.0\ntolerance_pct = 2.0\nreplace = true\n')
    a = scenario_assignment(loose, pool)
    assert all(abs(p.achieved_error_pct - 10.0) <= 2.0 + 1e-9 for p in a.picks)
    assert candidate_report(loose, pool).needed == 1 and candidate_report(strict, pool).needed == 15


def test_weekdays_only_and_holidays():
    days = source_days(sc("holidays = [2019-05-01]\n")).real
    assert dt.date(2019, 5, 1) not in {d.date for d in days}
    assert all(d.date.weekday() < 5 for d in days)
    excluded = source_days(sc("holidays = [2019-05-01]\n")).excluded
    assert any(why == "holiday" for _, why in excluded)


def test_hold_time_of_a_csv_source_is_recorded_in_the_generated_labels():
    p = scenario_pool(sc("hold_time_min = 15\npool_generated = 10\n"))
    assert p.source.hold_time_s == 900
    assert "(hold 900 s)" in next(d.source for d in p.pool.days if d.generated)


def test_eligible_actuals_use_only_strings_with_enough_candidates_everywhere():
    s = sc('actuals = "eligible"\nerror_pct = 10.0\n')
    p = scenario_pool(s)
    a = scenario_assignment(s, p)
    rep = candidate_report(s, p)
    ok_everywhere = set(p.actual_indices[np.all([lv.real_counts + lv.generated_counts >= 15
                                                 for lv in rep.levels if lv.error_pct in (5, 10, 15, 20)], axis=0)])
    assert {pick.actual_index for pick in a.picks} <= ok_everywhere


# ----------------------------------------------------------------------- the default pool


def test_default_pool_reads_the_bundled_strings_with_a_20_min_hold():
    assert DEFAULT_HOLD_TIME_S == 1200
    uci, arup = bundled_sources()
    x = np.stack([d.bits for d in arup[1]])
    runs = day_statistics(x, min_absence_s=0)["absences"]
    runs_long = day_statistics(x, min_absence_s=1200)["absences"]
    np.testing.assert_array_equal(runs, runs_long)                          # no absence shorter than 20 min is left
    assert 4.0 < day_statistics(x)["transitions"].mean() < 8.0              # raw PIR: 124 per day


@pytest.mark.parametrize("source_index, name", [(0, "uci"), (1, "arup")])
def test_default_pool_generated_statistics_match_the_real_strings(source_index, name):
    """Per source, 1000 generated days against the real weekdays (8 UCI, 18 Arup). Tolerances
    are about one standard error of the real mean (std / sqrt(n)): transitions 2.4/sqrt(8) = 0.8
    and 2.9/sqrt(18) = 0.7; occupied fraction 0.08/sqrt(8) = 0.03; arrival 0.6/sqrt(8) = 0.2 h and
    1.3/sqrt(18) = 0.3 h. Departure of the Arup desk is allowed 0.7 h: the generator does not
    reproduce its isolated late motion events (docs/occupancy.md §4)."""
    pool = build_default_pool(n_generated_per_source=1000)
    real = [d for d in pool.days if not d.generated and d.space_id.startswith(("uci", "arup")[source_index])]
    gen = [d for d in pool.days if d.generated and d.space_id.startswith(f"gen-{name}")]
    assert len(gen) == 1000
    r = day_statistics(np.stack([d.bits for d in real]))
    g = day_statistics(np.stack([d.bits for d in gen]))
    assert abs(g["transitions"].mean() - r["transitions"].mean()) < 0.8
    assert abs(g["occupied_fraction"].mean() - r["occupied_fraction"].mean()) < 0.03
    assert abs(np.nanmean(g["arrival_h"]) - np.nanmean(r["arrival_h"])) < (0.2, 0.3)[source_index]
    assert abs(np.nanmean(g["departure_h"]) - np.nanmean(r["departure_h"])) < (0.2, 0.7)[source_index]
    assert g["transitions"].mean() < 10                                     # office-like, not 68 a day
