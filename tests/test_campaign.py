"""Campaigns: expansion of the protocol, shared runs (and the declaration they rely on),
streaming KPIs = replay, crash-safe resume, dry-run coverage, robustness and claims on
hand-made tables."""
from __future__ import annotations

import dataclasses
import json
import os
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from thermalsim.building import ConfigError
from thermalsim.campaign.analysis import robustness_table
from thermalsim.campaign.plan import load_campaign
from thermalsim.campaign.runner import RUNS_DIR, execute_run, run_campaign
from thermalsim.scenario import scenario_from_text

BASE = ('[run]\nname = "b"\nstart_date = 2016-01-15\nduration_h = {hours}\nseed = 3\nseason = "winter"\n'
        '[weather]\nsource = "kitchener-waterloo-2016-01"\n[occupancy]\nsource = "bundled"\nactuals = "eligible"\n'
        '[controller]\nkind = "schedule"\n')


def make_campaign(tmp_path: Path, body: str, hours: float = 1.0) -> Path:
    (tmp_path / "base.toml").write_text(BASE.format(hours=hours))
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nname = "tiny"\nbase = "base.toml"\n' + body)
    return camp


def test_paper_campaign_expands_to_the_protocol_with_shared_runs():
    c = load_campaign(resources.files("thermalsim.deploy") / "campaigns" / "paper-winter.toml")
    per_day_per_strategy = 1 + 4 * 15          # 0 % once, then 4 levels x 15 patterns
    assert len(c.runs) == 20 * 6 * per_day_per_strategy
    assert all(d.date.weekday() < 5 for d in c.runs)
    sim = {r.strategy: 0 for r in c.runs}
    for r in c.simulated_runs:
        sim[r.strategy] += 1
    # schedule / setback / reactive read no occupancy forecast: one simulated run per date
    assert sim["schedule"] == sim["schedule-setback"] == sim["reactive"] == 20
    assert sim["mpc-ns"] == sim["mpc-sa"] == sim["mpc-ns-nominal"] == 20 * per_day_per_strategy
    shared = next(r for r in c.runs if r.strategy == "reactive" and r.error_pct == 20 and r.pattern == 3)
    assert shared.source.endswith("_reactive_e0_p0") and not shared.simulated
    spec = next(r for r in c.runs if r.strategy == "mpc-ns-nominal" and r.error_pct == 20 and r.pattern == 14)
    sc = scenario_from_text(c.scenario_text(spec), "x.toml")
    assert sc.controller == "mpc-ns" and not sc.spot_enabled and sc.occupancy_pattern == 14
    assert sc.controller_options == {"occupant_heat_comfort": "nominal", "comfort_margin_k": 0.0,
                                     "limit_margin_k": 0.0}
    sa = scenario_from_text(c.scenario_text(next(r for r in c.runs if r.strategy == "mpc-sa")), "x.toml")
    assert sa.spot_enabled and sa.occupancy_actuals == "eligible"
    # a different actual-occupancy draw per date, the same for every run of a date
    seeds = {(r.date, scenario_from_text(c.scenario_text(r), "x").seed) for r in c.runs[:200]}
    assert len({d for d, _ in seeds}) == len(seeds)


def test_bad_campaign_names_the_field(tmp_path):
    p = make_campaign(tmp_path, 'strategies = ["pid"]\ndates = [2016-01-12]\n')
    with pytest.raises(ConfigError, match="campaign.strategies"):
        load_campaign(p)
    p.write_text('[campaign]\nname = "x"\nbase = "base.toml"\ncontrollers = ["schedule"]\ndates = [2016-01-12]\n')
    with pytest.raises(ConfigError, match="replaced by 'strategies'"):
        load_campaign(p)
    p.write_text('[campaign]\nname = "x"\nbase = "base.toml"\ndates = [2016-01-12]\nstrategies = ["v"]\n'
                 '[strategy.v]\ncontroller = "mpc-ns"\noptions = { warp = 9 }\n')
    with pytest.raises(ConfigError, match="strategy.v.options.warp"):
        load_campaign(p)
    for controller in ('"pid"', '["mpc-ns"]'):     # an unknown name, and a value that is no name at all
        p.write_text('[campaign]\nname = "x"\nbase = "base.toml"\ndates = [2016-01-12]\nstrategies = ["v"]\n'
                     f'[strategy.v]\ncontroller = {controller}\n')
        with pytest.raises(ConfigError, match="strategy.v.controller"):
            load_campaign(p)


def _controller_at_tick_0(sc):
    """The controller core of a scenario and its declared inputs of tick 0, as the runtime
    hands them over (the sources' and the plant's release-phase messages)."""
    from thermalsim.runtime.core import TickInputs
    from thermalsim.runtime.plan import make_core
    from thermalsim.services.controller.core import ControllerCore

    core = ControllerCore.for_scenario(sc, "r1", name="controller")
    wanted = {i.topic for i in core.spec.inputs}
    released = {suffix: msg for name in ("weather", "occupancy", "plant")
                for suffix, msg in make_core(name, sc, "r1").release(0) if suffix in wanted}
    return core, TickInputs(0, {0: released}, frozenset((i.topic, i.lag_ticks) for i in core.spec.inputs))


def test_restrict_observation_enforces_the_declaration(monkeypatch):
    from thermalsim.control import registry
    from thermalsim.control.base import Decision
    from thermalsim.scenario import load_scenario

    class Liar:
        """Declares it reads no occupancy forecast, then reads it."""
        name = "liar"

        def __init__(self, ctx):
            self.n = len(ctx.building.room_ids)

        def decide(self, obs):
            busy = obs.occupancy_forecast[:, 0]          # undeclared: None here
            return Decision(20.0, 0.8, np.full(self.n, 0.1 * float(busy.sum())))

    spec = registry.ControllerSpec("liar", "test only", Liar, frozenset({"tick", "sim_time_s", "local_time",
                                                                         "previous", "t_oc_c"}))
    monkeypatch.setitem(registry.SPECS, "liar", spec)
    sc = dataclasses.replace(load_scenario("winter-day"), controller="liar")
    core, inputs = _controller_at_tick_0(sc)
    obs = core.observation(0, inputs)
    assert obs.occupancy_forecast is None and obs.weather_forecast_c is None and obs.t_oc_c is not None
    out = dict(core.step(0, inputs))
    assert out["control/ahu"].status == "fallback-schedule"            # fails loudly: recorded, not silent
    assert "TypeError" in out["svc/controller/error"].reason
    # the real declarations are complete: no controller falls back on a restricted observation
    for kind in ("schedule", "schedule-setback", "reactive"):
        assert registry.restrict_observation(obs, registry.controller_spec(kind)) is not None


@pytest.mark.parametrize("kind", ["schedule-setback", "reactive"])
def test_shared_runs_really_do_not_depend_on_the_error(tmp_path, kind):
    """What sharing assumes, simulated: a non-forecast controller gives the same KPIs at 0 % and
    at 20 % error (and the real declaration of it holds: no fallback decision)."""
    camp = make_campaign(tmp_path, f'dates = [2016-01-12]\nstrategies = ["{kind}"]\nerror_pct = [0, 20]\n'
                         'patterns = 1\n', hours=10.0)
    c = load_campaign(camp)
    ref, err = c.runs
    assert err.source == ref.key
    a = execute_run(c.scenario_text(ref), ref.key)
    b = execute_run(c.scenario_text(err), err.key)
    assert a.ok and b.ok and a.run_id != b.run_id
    assert a.kpis == b.kpis and a.kpis["occ_samples_pooled"] > 0
    assert a.cost["n_fallback_decisions"] == 0 and a.cost["n_error_reports"] == 0 and a.cost["n_controller_faults"] == 0


def test_streaming_kpis_equal_replay_bit_for_bit(tmp_path):
    """The lean run's kpis.json (KPIs accumulated from the messages) equals the kpis.json that
    `thermalsim replay` computes from its recording, key for key and bit for bit."""
    from thermalsim.cli import main

    camp = make_campaign(tmp_path, 'dates = [2016-01-12]\nstrategies = ["reactive+spot"]\nerror_pct = [0]\n'
                         'day_start = "warmup"\n[strategy."reactive+spot"]\ncontroller = "reactive"\nspot = true\n',
                         hours=11.0)
    c = load_campaign(camp)
    spec = c.runs[0]
    text = c.scenario_text(spec)
    sc = scenario_from_text(text, "x.toml")
    assert sc.warmup_days == 1 and not sc.reset_daily and sc.spot_enabled   # warm-up skipped alike by both
    out = execute_run(text, spec.key, keep_mcap="all")
    assert out.ok
    (tmp_path / "run.mcap").write_bytes(out.files["run.mcap"])
    assert main(["replay", str(tmp_path / "run.mcap"), "--out", str(tmp_path / "replay")]) == 0
    lean = json.loads(out.files["kpis.json"])
    batch = json.loads((tmp_path / "replay" / "kpis.json").read_text())
    assert lean["kpis"] == batch["kpis"] and lean["units"] == batch["units"] and lean["notes"] == batch["notes"]
    assert lean["run_id"] == batch["run_id"] and lean["complete"] is batch["complete"] is True
    assert lean["kpis"]["occ_samples_pooled"] > 0 and lean["kpis"]["disc_pct_iso_pooled"] is not None
    assert lean["assumptions"]["warmup_days"] == 1


def test_campaign_runs_resumes_and_redoes_only_missing_and_corrupt(tmp_path, caplog):
    camp = make_campaign(tmp_path, 'dates = [2016-01-12, 2016-01-13, 2016-01-14]\nstrategies = ["schedule"]\n'
                         'error_pct = [0, 20]\npatterns = 2\nworkers = 1\nkeep_mcap = "none"\n')
    c = load_campaign(camp)
    assert len(c.runs) == 9 and len(c.simulated_runs) == 3
    r1 = run_campaign(c, tmp_path / "out", progress=False)
    assert len(r1.table) == 9 and r1.n_simulated == 3
    assert (r1.table["shared_from"] != "").sum() == 6
    runs = tmp_path / "out" / RUNS_DIR
    assert not list(runs.rglob("*.mcap"))                                   # keep_mcap = "none"
    assert r1.table["disk_bytes"].dropna().gt(0).all()
    mtimes = {p.name: (p / "kpis.json").stat().st_mtime_ns for p in runs.iterdir()}
    # a truncated kpis.json, a missing run and a partial folder of a crashed sweep
    kj = runs / "2016-01-13_schedule_e0_p0" / "kpis.json"
    kj.write_text(kj.read_text()[:100])
    import shutil
    shutil.rmtree(runs / "2016-01-14_schedule_e0_p0")
    (runs / ".2016-01-14_schedule_e0_p0.tmp-999").mkdir()
    caplog.set_level("WARNING")
    r2 = run_campaign(c, tmp_path / "out", progress=False)
    assert r2.n_done_before == 1 and r2.n_simulated == 2 and r2.redone == ["2016-01-13_schedule_e0_p0"]
    assert str(kj) in caplog.text and "corrupt" in caplog.text and "partial run folder" in caplog.text
    assert (runs / "2016-01-12_schedule_e0_p0" / "kpis.json").stat().st_mtime_ns == mtimes["2016-01-12_schedule_e0_p0"]
    assert not list(runs.glob(".*"))
    cols = ["key", "ener_tot_kwh", "disc_pct_pooled"]
    pd.testing.assert_frame_equal(r1.table[cols], r2.table[cols])
    r3 = run_campaign(c, tmp_path / "out", progress=False)                  # nothing left to do
    assert r3.n_simulated == 0 and r3.n_done_before == 3


def test_failures_are_recorded_with_their_reason_and_redone(tmp_path):
    camp = make_campaign(tmp_path, 'dates = [2016-01-12, 2016-02-20]\nstrategies = ["schedule"]\nerror_pct = [0]\n'
                         'workers = 1\n')
    c = load_campaign(camp)
    res = run_campaign(c, tmp_path / "out", progress=False)
    assert list(res.failures) == ["2016-02-20_schedule_e0_p0"]
    doc = json.loads((tmp_path / "out" / "failures.json").read_text())
    assert "2016-02-20" in doc["2016-02-20_schedule_e0_p0"] or "weather" in doc["2016-02-20_schedule_e0_p0"].lower()
    assert not (tmp_path / "out" / RUNS_DIR / "2016-02-20_schedule_e0_p0").exists()
    assert (tmp_path / "out" / "failed" / "2016-02-20_schedule_e0_p0" / "error.txt").exists()
    assert len(res.table) == 1


def test_dry_run_checks_weather_and_occupancy_coverage(tmp_path, capsys):
    from thermalsim.cli import main

    camp = make_campaign(tmp_path, 'dates = [2016-01-12, 2016-02-22]\nstrategies = ["schedule", "mpc-ns"]\n'
                         'error_pct = [0, 20]\npatterns = 2\n')
    assert main(["sweep", str(camp), "--dry-run", "--no-progress"]) == 2
    cap = capsys.readouterr()
    assert "NOT COVERED: 2016-02-22" in cap.err and "2016-01-12" not in cap.err
    assert "shared" in cap.out and "mpc-ns" in cap.out
    camp2 = make_campaign(tmp_path, 'dates = [2016-01-12]\nstrategies = ["mpc-ns"]\nerror_pct = [0, 20]\n'
                          'patterns = 2\n')
    assert main(["sweep", str(camp2), "--dry-run", "--no-progress"]) == 0
    assert "inputs cover every simulated run" in capsys.readouterr().out


def test_robustness_by_hand():
    rows = [dict(date="d1", strategy="mpc-ns", error_pct=0.0, pattern=0, ener_tot_kwh=100.0, disc_pct_pooled=2.0,
                 shared_from="")]
    # at 20 %: 3 runs, 2 inside (|dE| <= 20, |dD| <= 5); the third fails both limits... no: comfort only
    for k, (e, d) in enumerate([(110.0, 6.0), (121.0, 2.0), (95.0, 7.5)]):
        rows.append(dict(date="d1", strategy="mpc-ns", error_pct=20.0, pattern=k, ener_tot_kwh=e, disc_pct_pooled=d,
                         shared_from=""))
    r = robustness_table(pd.DataFrame(rows)).iloc[0]
    assert r["strategy"] == "mpc-ns" and r["error_pct"] == 20.0
    assert r["robust_mean_pct"] == pytest.approx(100.0 / 3) and r["inside_pct"] == pytest.approx(100.0 / 3)
    assert r["n_out_energy"] == 1 and r["n_out_comfort"] == 1 and not r["shared"]


def test_bootstrap_interval_over_days():
    from thermalsim.campaign.analysis import bootstrap_ci
    t = pd.DataFrame({"date": [f"d{i}" for i in range(10)], "v": np.arange(10.0)})
    est, lo, hi = bootstrap_ci(t, value="v", n_boot=500)
    assert est == 4.5 and lo < 4.5 < hi and 2.0 < lo and hi < 7.0
    slow = bootstrap_ci(t, lambda x: float(x["v"].mean()), n_boot=500)
    assert slow == (est, lo, hi)                     # same resamples, same interval
    one = bootstrap_ci(t.iloc[:1], value="v")
    assert one[0] == 0.0 and math.isnan(one[1])
    t["inside"], t["runs"] = 1.0, 2.0
    assert bootstrap_ci(t, num="inside", den="runs", n_boot=100)[:3] == (50.0, 50.0, 50.0)


def test_claims_on_hand_made_tables():
    from thermalsim.campaign.claims import claims_markdown, evaluate_claims

    def table(season_energy: float, ns_spread: float) -> pd.DataFrame:
        rows = []
        for strat, e0, d0, spread in [("schedule", 1.2, 100.0, 0.0), ("schedule-setback", 1.5, 60.0, 0.0),
                                      ("reactive", 1.4, 55.0, 0.0), ("mpc-ns", 1.0, 5.0, ns_spread),
                                      ("mpc-sa", 0.8, 2.0, 1.0)]:
            for day in ("d1", "d2", "d3"):
                rows.append(dict(date=day, strategy=strat, error_pct=0.0, pattern=0, ener_tot_kwh=e0 * season_energy,
                                 disc_pct_pooled=d0, shared_from="", lim_viol_kh=3.0 if strat == "schedule" else 0.0))
                for level, scale in ((5.0, 0.1), (20.0, 1.0)):
                    for k in range(3):
                        rows.append(dict(date=day, strategy=strat, error_pct=level, pattern=k,
                                         ener_tot_kwh=e0 * season_energy + scale * spread * k,
                                         disc_pct_pooled=d0 + scale * spread * k / 3, shared_from="",
                                         lim_viol_kh=0.0))
        return pd.DataFrame(rows)

    claims = evaluate_claims(table(100.0, 30.0), table(50.0, 30.0), n_boot=200)
    by = {(c.number, c.season): c for c in claims}
    assert by[(1, "both")].verdict == "agrees"
    assert by[(2, "winter")].verdict == "agrees" and "VIOLATES the room limits" in by[(2, "winter")].ours
    assert by[(3, "winter")].verdict == "agrees" and by[(3, "summer")].verdict == "agrees"
    calm = evaluate_claims(table(100.0, 0.0), table(50.0, 0.0), n_boot=200)
    c3 = next(c for c in calm if c.number == 3 and c.season == "winter")
    assert c3.verdict == "differs" and "failed the ±20 kWh limit" in c3.mechanism   # both stay at 100 %
    md = claims_markdown(claims)
    assert md.startswith("| # | paper |") and "agrees" in md and len(claims) == 10


def test_report_tables_match_the_stored_runs(tmp_path):
    """`thermalsim report` on a campaign folder: every table is recomputed here from the runs'
    own kpis.json files, and the page links only to files beside it (opens offline)."""
    import re

    from thermalsim.cli import main

    camp = make_campaign(tmp_path, 'dates = [2016-01-12, 2016-01-13]\nstrategies = ["schedule", "reactive"]\n'
                         'error_pct = [0, 20]\npatterns = 2\nworkers = 1\n', hours=11.0)
    assert main(["sweep", str(camp), "--out", str(tmp_path / "camp"), "--no-progress", "--no-report"]) == 0
    assert main(["report", str(tmp_path / "camp"), "--bootstrap", "200"]) == 0
    report = tmp_path / "camp" / "report"
    page = (report / "index.html").read_text()
    # recompute from the stored runs
    docs = {p.name: json.loads((p / "kpis.json").read_text()) for p in (tmp_path / "camp" / RUNS_DIR).iterdir()}
    perfect = pd.read_csv(report / "winter_perfect_prediction.csv").set_index("strategy")
    for strat in ("schedule", "reactive"):
        ours = [docs[f"{d}_{strat}_e0_p0"]["kpis"] for d in ("2016-01-12", "2016-01-13")]
        e = np.mean([k["ener_tot_kwh"] for k in ours])
        dd = np.mean([k["disc_pct_pooled"] for k in ours])
        assert perfect.loc[strat, "energy_mean_kwh"] == pytest.approx(e, rel=1e-12)
        assert perfect.loc[strat, "disc_mean_pct"] == pytest.approx(dd, rel=1e-12)
        assert f"{e:.2f}" in page
    rob = pd.read_csv(report / "winter_robustness.csv")
    assert set(rob["error_pct"]) == {20.0} and rob["shared"].all() and (rob["robust_mean_pct"] == 100.0).all()
    costs = pd.read_csv(report / "winter_costs.csv").set_index("strategy")
    assert costs.loc["schedule", "simulated"] == 2 and costs.loc["schedule", "shared"] == 4
    assert (costs["cpu_per_run_s"] > 0).all()
    claims = pd.read_csv(report / "claims.csv")
    assert set(claims["number"]) == {2, 3, 4, 6} and (claims["verdict"] == "not tested").all()
    links = re.findall(r"(?:src|href)='([^']+)'", page)
    assert links and all(not re.match(r"[a-z]+://", link) and (report / link).exists() for link in links)
    assert all((report / f).exists() for f in ("winter_energy_discomfort.png", "claims.csv"))


def test_one_sweep_at_a_time_per_folder(tmp_path):
    from thermalsim.campaign.runner import SweepLockedError, sweep_lock

    c = load_campaign(make_campaign(tmp_path, 'dates = [2016-01-12]\nstrategies = ["schedule"]\nerror_pct = [0]\n'))
    out = tmp_path / "out"
    out.mkdir()
    with sweep_lock(out):
        with pytest.raises(SweepLockedError, match=f"{out}: another sweep \\(pid {os.getpid()}\\)"):
            run_campaign(c, out, progress=False)
    assert run_campaign(c, out, progress=False).n_simulated == 1      # released: the next sweep runs


def test_solver_round_off_in_a_plan_does_not_abort_the_run(monkeypatch):
    """An MPC plan with a heater duty of -1.7e-13 (HiGHS round-off, seen in a campaign) used to
    make the AhuCommand invalid and abort the run; the command is clipped to its range."""
    from thermalsim.control import registry
    from thermalsim.control.base import Decision
    from thermalsim.protocols import encode
    from thermalsim.scenario import load_scenario

    class RoundOff:
        name = "round-off"

        def __init__(self, ctx):
            self.n = len(ctx.building.room_ids)

        def decide(self, obs):
            duty = np.full(self.n, 0.5)
            duty[-1] = -1.7107974844873544e-13
            return Decision(20.0, 0.8, np.full(self.n, 0.1), planned_heater_duty=duty,
                            planned_fan_effect_pmv=np.full(self.n, 1.0 + 1e-12))

    monkeypatch.setitem(registry.SPECS, "round-off", registry.ControllerSpec(
        "round-off", "test only", RoundOff, registry.OBSERVATION_FIELDS))
    sc = dataclasses.replace(load_scenario("winter-day"), controller="round-off")
    core, inputs = _controller_at_tick_0(sc)
    cmd = dict(core.step(0, inputs))["control/ahu"]
    assert cmd.planned_heater_duty[-1] == 0.0 and cmd.planned_fan_effect_pmv[0] == 1.0
    assert encode(cmd)                                                 # valid on the wire


def test_committed_paper_results_are_complete_and_match_their_report():
    """docs/results/paper: every committed season of the paper's campaign is its whole plan (no
    partial aggregate), its runs finished without failure, fallback or wall-clock guard, and the
    committed report's tables are what the committed results give."""
    from thermalsim.campaign.analysis import perfect_prediction_table, robustness_table
    from thermalsim.campaign.report import load_campaign_results

    root = Path(__file__).resolve().parents[1] / "docs" / "results" / "paper"
    seasons = sorted(p.parent.name for p in root.glob("*/results.csv"))
    assert seasons, f"{root}: no committed season"
    claims = pd.read_csv(root / "report" / "claims.csv")
    for season in seasons:
        table, manifest = load_campaign_results(root / season)
        assert manifest["season"] == season and manifest["name"] == f"paper-{season}"
        assert len(table) == manifest["n_runs"] and table["key"].is_unique
        assert (table["shared_from"] == "").sum() == manifest["n_simulated"]
        assert set(table["date"]) == set(manifest["dates"]) and len(manifest["error_pct"]) == 5
        assert table["ener_tot_kwh"].notna().all() and (table["ctrl_wallclock_guard_n"] == 0).all()
        for name, fresh in (("perfect_prediction", perfect_prediction_table(table)),
                            ("robustness", robustness_table(table))):
            stored = pd.read_csv(root / "report" / f"{season}_{name}.csv")
            pd.testing.assert_frame_equal(fresh.reset_index(drop=True), stored, check_dtype=False, rtol=1e-12)
            in_season = pd.read_csv(root / season / f"{name}.csv")
            pd.testing.assert_frame_equal(fresh.reset_index(drop=True), in_season, check_dtype=False, rtol=1e-12)
        assert (claims["season"] == season).any()
    assert set(claims["verdict"]) <= {"agrees", "partly", "differs", "not tested"}


def test_committed_quick_results_match_their_report():
    """docs/results/quick: the committed report's tables are what the committed results give
    (the stored runs' KPIs, collected into results.csv by the sweep)."""
    from thermalsim.campaign.analysis import perfect_prediction_table, robustness_table
    from thermalsim.campaign.report import load_campaign_results

    root = Path(__file__).resolve().parents[1] / "docs" / "results" / "quick"
    for season in ("winter", "summer"):
        table, manifest = load_campaign_results(root / season)
        assert manifest["season"] == season and len(table) == manifest["n_runs"]
        for name, fresh in (("perfect_prediction", perfect_prediction_table(table)),
                            ("robustness", robustness_table(table))):
            stored = pd.read_csv(root / "report" / f"{season}_{name}.csv")
            pd.testing.assert_frame_equal(fresh.reset_index(drop=True), stored, check_dtype=False, rtol=1e-12)
    claims = pd.read_csv(root / "report" / "claims.csv")
    assert set(claims["verdict"]) <= {"agrees", "partly", "differs", "not tested"} and len(claims) == 10
