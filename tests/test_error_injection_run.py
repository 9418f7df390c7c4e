"""Issue 3: a run at 20 % error records actual and predicted occupancy; the error is recomputable."""
from __future__ import annotations

import numpy as np
import pytest

from thermalsim.occupancy.strings import forecast_10min
from thermalsim.recording.reader import decoded_messages, load_run
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario


def test_20pct_run_records_actual_and_prediction(make_scenario, tmp_path):
    sc = load_scenario(make_scenario("err20", hours=24.0, error=20.0, pattern=3))
    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    run = load_run(path)
    plans = [m for topic, m in decoded_messages(path) if topic.endswith("occupancy/day-plan")]
    assert len(plans) == 1 and plans[0].target_error_pct == 20.0
    plan = plans[0]
    predicted = np.array(plan.predicted, dtype=np.uint8)                # (rooms, 2880)
    actual = run.occupied.T                                             # (rooms, 2880), as the plant saw it
    recomputed = (predicted != actual).mean(axis=1) * 100
    np.testing.assert_allclose(recomputed, plan.achieved_error_pct, atol=1e-9)
    assert np.all(np.abs(recomputed - 20.0) <= sc.occupancy_tolerance_pct)
    # every 10-min forecast the controller got is the paper's rule applied to the prediction
    f10 = forecast_10min(predicted)
    for tick, fc in run.predicted_occupancy.items():
        j = tick // 20
        n = min(fc.shape[1], 144 - j)
        np.testing.assert_array_equal(fc[:, :n], f10[:, j:j + n])


def test_same_seed_same_picks_other_pattern_other_picks(make_scenario, tmp_path):
    a = run_inprocess(load_scenario(make_scenario("p3", hours=0.5, error=20.0, pattern=3)), tmp_path / "a.mcap",
                      progress=False)
    b = run_inprocess(load_scenario(make_scenario("p3", hours=0.5, error=20.0, pattern=3)), tmp_path / "b.mcap",
                      progress=False)
    c = run_inprocess(load_scenario(make_scenario("p4", hours=0.5, error=20.0, pattern=4)), tmp_path / "c.mcap",
                      progress=False)
    plan = lambda p: next(m for t, m in decoded_messages(p) if t.endswith("occupancy/day-plan"))
    assert plan(a).predicted == plan(b).predicted
    assert plan(a).predicted != plan(c).predicted
    assert a.read_bytes() == b.read_bytes()


def test_no_candidate_is_a_clear_error(make_scenario):
    from thermalsim.occupancy.injection import NoCandidateError
    from thermalsim.services.occupancy.core import OccupancyCore

    sc = load_scenario(make_scenario("e5", hours=0.5, error=5.0))
    with pytest.raises(NoCandidateError, match="5 % ± 1 pp"):
        OccupancyCore.for_scenario(sc, sc.run_id)


def test_weather_forecast_error_reaches_the_controller_only(make_scenario, tmp_path):
    import dataclasses

    from thermalsim.services.weather.core import WeatherCore

    sc = load_scenario(make_scenario("wx", hours=2.0))
    noisy = dataclasses.replace(sc, forecast_uncertainty="high")
    clean_core, noisy_core = WeatherCore.for_scenario(sc, "r"), WeatherCore.for_scenario(noisy, "r")
    np.testing.assert_array_equal(clean_core.actual_c, noisy_core.actual_c)       # the plant's weather is real
    f0, f1 = clean_core.forecast(120), noisy_core.forecast(120)
    assert np.abs(f1 - f0).max() > 0.01                                            # the forecast is not
    np.testing.assert_array_equal(f1, WeatherCore.for_scenario(noisy, "r").forecast(120))     # seeded: reproducible
    np.testing.assert_allclose(clean_core.forecast(120)[:6].mean(),
                               clean_core.actual_c[120:240].mean(), atol=1e-9)      # perfect forecast = interval means


def test_replay_recomputes_the_injected_error(make_scenario, tmp_path, capsys):
    from thermalsim.cli import main

    sc = load_scenario(make_scenario("rep20", hours=24.0, error=20.0, pattern=1))
    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    run = load_run(path)
    assert run.predicted_occupied is not None and run.predicted_occupied.shape == run.occupied.shape
    assert main(["replay", str(path), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    line = next(l for l in out.splitlines() if l.startswith("prediction error"))
    mean = float(line.rsplit("mean", 1)[1].strip().rstrip("%"))
    assert abs(mean - 20.0) <= sc.occupancy_tolerance_pct


def test_eligible_actuals_share_days_across_levels(make_scenario):
    import dataclasses

    from thermalsim.services.occupancy.core import OccupancyCore

    base = load_scenario(make_scenario("elig", hours=0.5))
    cores = {e: OccupancyCore.for_scenario(dataclasses.replace(base, occupancy_actuals="eligible", occupancy_error_pct=e), "r")
             for e in (0.0, 5.0, 20.0)}
    actual = {e: {r: c.assignment.actual[r].tobytes() for r in base.rooms} for e, c in cores.items()}
    assert actual[0.0] == actual[5.0] == actual[20.0]          # the same actual days at every level
    for e in (5.0, 20.0):
        achieved = [p.achieved_error_pct for p in cores[e].assignment.picks]
        assert all(abs(a - e) <= base.occupancy_tolerance_pct for a in achieved)


def test_occupancy_core_forecasts_are_the_injectors(make_scenario):
    """The core forms each decision's forecast from rows made once per run: the same values as
    ``injector.forecast_at`` (with an injected error), and its error past the data."""
    from thermalsim.services.occupancy.core import OccupancyCore

    sc = load_scenario(make_scenario("fc", hours=2.0, error=20.0, pattern=3))
    core = OccupancyCore.for_scenario(sc, sc.run_id)
    n_checked = 0
    for tick in range(0, sc.n_ticks, core.period):
        msgs = dict(core.release(tick))
        want = core.injector.forecast_at(tick, core.horizon)
        assert msgs["occupancy/forecast"].occupied == tuple(tuple(int(x) for x in want[r]) for r in core.rooms)
        n_checked += 1
    assert n_checked == sc.n_ticks // core.period
    past = core.injector.n_ticks - core.horizon * 20 + 20        # the horizon runs one interval past the data
    with pytest.raises(ValueError, match="data end at"):
        core.release(past)
