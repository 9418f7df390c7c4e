"""`thermalsim analyse-errors`: pattern features checked by hand, and the analysis of a tiny
campaign built here checked against what its runs recorded (the predicted strings of the
occupancy service's day plan), with and without the run folders' scenarios and results.csv."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from thermalsim.campaign.errors import level_difference, parse_run_key
from thermalsim.occupancy.features import controller_view, pattern_features, source_family, zone_features
from thermalsim.occupancy.strings import SAMPLES_PER_DAY

H = 120  # 30-s samples per hour

BASE = ('[run]\nname = "b"\nstart_date = 2016-01-15\nduration_h = {hours}\nseed = 3\nseason = "winter"\n'
        '[weather]\nsource = "kitchener-waterloo-2016-01"\n[occupancy]\nsource = "bundled"\nactuals = "eligible"\n'
        '[controller]\nkind = "mpc-ns"\n')


def make_campaign(tmp_path: Path, body: str, hours: float = 1.0, name: str = "c.toml") -> Path:
    """A campaign file over a short winter base scenario (as tests/test_campaign.py builds them)."""
    (tmp_path / "base.toml").write_text(BASE.format(hours=hours))
    camp = tmp_path / name
    camp.write_text('[campaign]\nname = "tiny"\nbase = "base.toml"\n' + body)
    return camp


def _day(*spans_h: tuple[float, float]) -> np.ndarray:
    b = np.zeros(SAMPLES_PER_DAY, dtype=np.uint8)
    for start, stop in spans_h:
        b[int(round(start * H)):int(round(stop * H))] = 1
    return b


def test_pattern_features_by_hand():
    # actual 08:00-17:00; predicted 09:00-12:00 and 13:00-18:00
    f = pattern_features(_day((8, 17)), _day((9, 12), (13, 18)))
    # occupied 9 h = 1080 samples; under-predicted 08-09 and 12-13 = 240; over-predicted 17-18 = 120
    assert f["actual_occupied_h"] == 9.0
    assert f["arrival_delay_h"] == 1.0 and f["actual_arrival_h"] == 8.0 and f["predicted_arrival_h"] == 9.0
    assert f["departure_early_h"] == -1.0 and f["predicted_departure_h"] == 18.0
    assert f["under_pct"] == pytest.approx(100 * 240 / 1080)
    assert f["over_pct"] == pytest.approx(100 * 120 / (2880 - 1080))
    assert f["achieved_error_pct"] == pytest.approx(100 * 360 / 2880)          # 12.5 %
    assert f["first_hour_under_min"] == 60.0 and f["longest_under_h"] == 1.0
    assert f["flips_actual"] == 2 and f["flips_predicted"] == 4


def test_pattern_features_of_an_empty_prediction_and_an_empty_day():
    f = pattern_features(_day((8, 10)), np.zeros(SAMPLES_PER_DAY, dtype=np.uint8))
    assert f["predicted_arrival_h"] == 24.0 and f["arrival_delay_h"] == 16.0 and f["under_pct"] == 100.0
    assert f["first_hour_under_min"] == 60.0
    g = pattern_features(np.zeros(SAMPLES_PER_DAY, dtype=np.uint8), _day((8, 9)))
    assert np.isnan(g["actual_arrival_h"]) and np.isnan(g["first_hour_under_min"]) and g["under_pct"] == 0.0
    with pytest.raises(ValueError, match="2880"):
        pattern_features(np.zeros(10, dtype=np.uint8), np.zeros(10, dtype=np.uint8))


def test_zone_features_by_hand():
    # one zone of two rooms: A occupied 08:00-10:00, predicted 09:05-09:06 only; B occupied
    # 08:30-10:00, predicted empty. In the 10-min view A's one predicted minute covers 09:00-09:10;
    # so the zone is uncovered 08:00-09:00 for A (1 h) and 08:30-09:00 + 09:10-10:00 for both
    a = {"A": _day((8, 10)), "B": _day((8.5, 10))}
    p = {"A": _day((9 + 5 / 60, 9 + 6 / 60)), "B": np.zeros(SAMPLES_PER_DAY, dtype=np.uint8)}
    view = controller_view(p["A"])
    assert view.sum() == 20 and view[9 * H:9 * H + 20].all()
    z = zone_features(a, p, {"z": ("A", "B")})
    uncovered_h = (1.0 + 50 / 60) + (0.5 + 50 / 60)       # A: 08:00-09:00, 09:10-10:00; B: 08:30-09:00, 09:10-10:00
    assert z["zone_uncovered_room_h"] == pytest.approx(uncovered_h)
    assert z["zone_uncovered_pct"] == pytest.approx(100 * uncovered_h / 3.5)
    assert z["zone_arrival_delay_h"] == pytest.approx(1.0)                  # 09:00 predicted vs 08:00 actual
    # two zones of one room each: B's own empty prediction now leaves B uncovered all its 1.5 h
    z2 = zone_features(a, p, {"za": ("A",), "zb": ("B",)})
    assert z2["zone_uncovered_room_h"] == pytest.approx((1.0 + 50 / 60) + 1.5)
    assert z2["zone_arrival_delay_h"] == pytest.approx((1.0 + (24.0 - 8.5)) / 2)   # zb predicted empty: 24 h


def test_source_family_and_run_keys():
    assert source_family("uci-occupancy-detection/datatest.txt") == "uci-occupancy-detection"
    assert source_family("generated:page2008-perday calibrated on arup-desk/occupancy_train_d1motion.csv "
                         "(hold 1200 s) seed=1 spawn_key=(1,)") == "arup-desk"
    assert source_family("generated:page2008-perday calibrated on a/x.txt+a/y.txt (hold 1200 s)") == "a"
    assert source_family("/data/office.csv") == "office.csv"
    assert parse_run_key("2016-01-04_mpc-ns_e15_p3") == ("2016-01-04", "mpc-ns", 15.0, 3, "none")
    assert parse_run_key("2016-01-04_my+ns_e0_p0_wlow") == ("2016-01-04", "my+ns", 0.0, 0, "low")
    assert parse_run_key("report") is None and parse_run_key("2016-13-01_x_e1_p1") is None


def test_level_difference_by_hand():
    # 3 days; level 10: robust 2/2, 1/2, 0/2 (100, 50, 0 %); level 20: 2/2 each day (100 %)
    rows = []
    for d, flags in zip(("d1", "d2", "d3"), ([True, True], [True, False], [False, False])):
        rows += [{"strategy": "s", "date": d, "error_pct": 10.0, "pattern": i, "robust": f} for i, f in enumerate(flags)]
        rows += [{"strategy": "s", "date": d, "error_pct": 20.0, "pattern": i, "robust": True} for i in range(2)]
    r = level_difference(pd.DataFrame(rows), "s", 10.0, 20.0, n_boot=500)
    assert r["robust_a_pct"] == 50.0 and r["robust_b_pct"] == 100.0 and r["diff_pp"] == 50.0
    assert r["days_b_above"] == 2 and r["days_equal"] == 1 and r["days_b_below"] == 0
    assert 0.0 <= r["ci_days_low"] <= 50.0 <= r["ci_days_high"] <= 100.0
    assert r["ci_days_patterns_low"] <= 50.0 <= r["ci_days_patterns_high"]
    # resampling the patterns as well widens the interval: day d2's 1/2 can draw 0/2 or 2/2
    assert r["ci_days_patterns_high"] - r["ci_days_patterns_low"] >= r["ci_days_high"] - r["ci_days_low"]


@pytest.fixture(scope="module")
def tiny_campaign(tmp_path_factory) -> Path:
    """Two days of mpc-ns at 0 and 20 % with two patterns, 00:00-10:00 (the morning arrivals), recordings kept."""
    from thermalsim.cli import main

    tmp = tmp_path_factory.mktemp("errors")
    camp = make_campaign(tmp, 'dates = [2016-01-12, 2016-01-13]\nstrategies = ["mpc-ns"]\nerror_pct = [0, 20]\n'
                         'patterns = 2\nworkers = 1\nkeep_mcap = "all"\n', hours=10.0)
    out = tmp / "camp"
    assert main(["sweep", str(camp), "--out", str(out), "--no-progress", "--no-report"]) == 0
    return out


def _recorded_predictions(mcap: Path) -> dict[str, np.ndarray]:
    from thermalsim.recording.reader import decoded_messages

    for _topic, msg in decoded_messages(mcap):
        if type(msg).__name__ == "OccupancyDayPlan" and msg.day == 0:
            return {r: np.array(p, dtype=np.uint8) for r, p in zip(msg.room_ids, msg.predicted)}
    raise AssertionError(f"{mcap}: no day plan")


def test_analyse_errors_on_a_tiny_campaign_matches_the_recorded_predictions(tiny_campaign, tmp_path, capsys):
    from thermalsim.cli import main

    assert main(["analyse-errors", str(tiny_campaign), "--out", str(tmp_path / "a"), "--bootstrap", "200",
                 "--draws", "50", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "| mpc-ns | 20 | 4 |" in printed
    pats = pd.read_csv(tmp_path / "a" / "winter_error_patterns.csv")
    assert len(pats) == 2 * (1 + 2) * 5                                  # days x (0 % + patterns) x rooms
    assert (pats.loc[pats["error_pct"] == 0, "achieved_error_pct"] == 0).all()
    runs_dir = tiny_campaign / "runs"
    # each run's features are those of the predicted strings its occupancy service published
    from thermalsim.occupancy.setup import scenario_assignment, scenario_pool
    from thermalsim.scenario import scenario_from_text
    for key in ("2016-01-12_mpc-ns_e20_p1", "2016-01-13_mpc-ns_e20_p0"):
        date, _s, e, pat, _w = parse_run_key(key)
        recorded = _recorded_predictions(runs_dir / key / "run.mcap")
        sc = scenario_from_text((runs_dir / key / "scenario.toml").read_text())
        actual = scenario_assignment(sc, scenario_pool(sc)).actual
        for room, pred in recorded.items():
            row = pats[(pats["date"] == date) & (pats["error_pct"] == e) & (pats["pattern"] == pat)
                       & (pats["room"] == room)].iloc[0]
            want = pattern_features(actual[room][:SAMPLES_PER_DAY], pred)
            for k, v in want.items():
                assert row[k] == pytest.approx(v, nan_ok=True), (key, room, k)
            assert row["achieved_error_pct"] == pytest.approx(20.0, abs=1.0)   # the ±1 pp window
    runs = pd.read_csv(tmp_path / "a" / "winter_error_runs.csv")
    res = pd.read_csv(tiny_campaign / "results.csv").set_index("key")
    for r in runs.itertuples():
        key = f"{r.date}_mpc-ns_e{r.error_pct:g}_p{r.pattern}"
        ref = res.loc[f"{r.date}_mpc-ns_e0_p0"]
        assert r.d_disc_pp == pytest.approx(res.loc[key, "disc_pct_pooled"] - ref["disc_pct_pooled"])
        assert r.d_energy_kwh == pytest.approx(res.loc[key, "ener_tot_kwh"] - ref["ener_tot_kwh"])
        assert r.robust == (abs(r.d_energy_kwh) <= 20 and abs(r.d_disc_pp) <= 5)
    md = (tmp_path / "a" / "winter_error_levels.md").read_text()
    assert "# Error levels: winter" in md and "zone uncovered" in md and "PARTIAL" not in md
    draws = pd.read_csv(tmp_path / "a" / "winter_error_draw_levels.csv")
    assert set(draws["candidates"]) == {"all", "same data set"} and (draws["n_draws"] == 50).all()


def test_analyse_errors_without_scenarios_or_results_gives_the_same_tables(tiny_campaign, tmp_path):
    """keep_mcap = "failed"/"none" keeps scenario.toml; a committed folder has only results.csv and
    campaign.json: the plan is rebuilt from the campaign file; a sweep still running has no
    results.csv: the finished run folders are read."""
    from thermalsim.cli import main

    args = ["--bootstrap", "200", "--draws", "20", "--no-progress"]
    assert main(["analyse-errors", str(tiny_campaign), "--out", str(tmp_path / "full"), *args]) == 0
    assert main(["analyse-errors", str(tiny_campaign), "--out", str(tmp_path / "again"), *args]) == 0
    for f in (tmp_path / "full").iterdir():                              # deterministic: seeded draws and bootstrap
        assert f.read_bytes() == (tmp_path / "again" / f.name).read_bytes(), f.name
    lean = tmp_path / "lean"
    lean.mkdir()
    for f in ("results.csv", "campaign.json"):
        shutil.copy(tiny_campaign / f, lean / f)
    assert main(["analyse-errors", str(lean), "--out", str(tmp_path / "lean-out"), *args]) == 0
    partial = tmp_path / "partial"
    shutil.copytree(tiny_campaign / "runs", partial / "runs", ignore=shutil.ignore_patterns("*.mcap"))
    shutil.copy(tiny_campaign / "campaign.json", partial / "campaign.json")
    (partial / "runs" / ".2016-01-13_mpc-ns_e20_p0.tmp-1").mkdir()       # a run being written: skipped
    assert main(["analyse-errors", str(partial), "--out", str(tmp_path / "partial-out"), *args]) == 0
    cols = ["date", "error_pct", "pattern", "d_disc_pp", "d_energy_kwh", "robust", "zone_uncovered_room_h"]
    full = pd.read_csv(tmp_path / "full" / "winter_error_runs.csv")[cols]
    pd.testing.assert_frame_equal(full, pd.read_csv(tmp_path / "lean-out" / "winter_error_runs.csv")[cols])
    pd.testing.assert_frame_equal(full, pd.read_csv(tmp_path / "partial-out" / "winter_error_runs.csv")[cols])
    assert "PARTIAL" in (tmp_path / "partial-out" / "winter_error_levels.md").read_text()


def test_analyse_errors_bad_input_names_the_problem(tiny_campaign, tmp_path, capsys):
    from thermalsim.cli import main

    assert main(["analyse-errors", str(tmp_path / "nothing-here")]) == 2
    assert "no campaign folder" in capsys.readouterr().err
    lean = tmp_path / "lean"
    lean.mkdir()
    shutil.copy(tiny_campaign / "results.csv", lean / "results.csv")
    doc = json.loads((tiny_campaign / "campaign.json").read_text())
    doc["source"], doc["name"] = str(tmp_path / "gone.toml"), "no-such-campaign"
    (lean / "campaign.json").write_text(json.dumps(doc))
    assert main(["analyse-errors", str(lean), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--campaign" in err and str(lean) in err and "Traceback" not in err
    other = make_campaign(tmp_path, 'dates = [2016-01-12]\nstrategies = ["mpc-ns"]\nerror_pct = [0, 20]\n'
                          'patterns = 2\n', name="other.toml")
    assert main(["analyse-errors", str(lean), "--campaign", str(other), "--out", str(tmp_path / "o")]) == 2
    assert "plan_hash" in capsys.readouterr().err


def test_logistic_fit_by_hand():
    from thermalsim.campaign.errors import logistic_fit

    # at x = 0 one of four fails (p = 1/4: b0 = ln 1/3); at x = 1 three of four (b0 + b1 = ln 3)
    b0, b1 = logistic_fit(np.array([0, 0, 0, 0, 1, 1, 1, 1.0]), np.array([1, 0, 0, 0, 1, 1, 1, 0.0]))
    assert b0 == pytest.approx(np.log(1 / 3), abs=1e-4) and b1 == pytest.approx(2 * np.log(3), abs=1e-4)


def test_intervention_edits_by_hand():
    """tools/error_level_intervention.py: each edit removes exactly the error it names."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "error_level_intervention", Path(__file__).parent.parent / "tools" / "error_level_intervention.py")
    tool = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(tool)
    a, p = _day((8, 17)), _day((9, 12), (13, 16), (17, 18))
    assert (tool.EDITS["no-under"](a, p) == (a | p)).all()
    arrival = tool.EDITS["arrival"](a, p)              # 08-09 filled, the lunch gap and 16-17 kept
    assert (arrival == _day((8, 12), (13, 16), (17, 18))).all()
    departure = tool.EDITS["departure"](a, p)          # p's last occupied sample is 18:00: nothing to fill
    assert (departure == p).all()
    assert (tool.EDITS["departure"](a, _day((9, 15))) == _day((9, 17))).all()
    assert (tool.EDITS["no-over"](a, p) == _day((9, 12), (13, 16))).all()
    # zone: A occupied 08-10 predicted 09-10; B occupied 08-10 predicted empty -> 08-09 uncovered for both
    act = {"A": _day((8, 10)), "B": _day((8, 10))}
    pred = {"A": _day((9, 10)), "B": np.zeros(SAMPLES_PER_DAY, dtype=np.uint8)}
    cover = tool._zone_cover(act, pred, {"z": ("A", "B")})
    assert (cover["A"] == _day((8, 10))).all() and (cover["B"] == _day((8, 9))).all()
    only = tool._zone_only(act, pred, {"z": ("A", "B")})
    assert (only["A"] == _day((9, 10))).all() and (only["B"] == _day((9, 10))).all()
