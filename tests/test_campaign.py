"""Campaigns: expansion of the protocol, resumable runs, robustness (Eq. 14) on a hand-made table."""
from __future__ import annotations

import datetime as dt

import pandas as pd
import pytest

from thermalsim.building import ConfigError
from thermalsim.campaign.analysis import robustness_table
from thermalsim.campaign.plan import load_campaign
from thermalsim.campaign.runner import run_campaign
from thermalsim.scenario import scenario_from_text


def test_paper_campaign_expands_to_the_protocol():
    from importlib import resources
    c = load_campaign(resources.files("thermalsim.deploy") / "campaigns" / "paper-winter.toml")
    per_day_per_controller = 1 + 4 * 15          # 0 % once, then 4 levels x 15 patterns
    assert len(c.runs) == 20 * 4 * per_day_per_controller
    assert all(d.date.weekday() < 5 for d in c.runs)
    spec = next(r for r in c.runs if r.controller == "mpc-sa" and r.error_pct == 20 and r.pattern == 14)
    sc = scenario_from_text(c.scenario_text(spec), "x.toml")
    assert sc.controller == "mpc-sa" and sc.spot_enabled and sc.occupancy_error_pct == 20 and sc.occupancy_pattern == 14
    assert sc.occupancy_actuals == "eligible"


def test_bad_campaign_names_the_field(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[campaign]\nname = "x"\nbase = "winter-day"\ncontrollers = ["pid"]\ndates = [2016-01-12]\n')
    with pytest.raises(ConfigError, match="campaign.controllers"):
        load_campaign(p)


def test_robustness_by_hand():
    rows = []
    # one day, NS: reference 100 kWh / 2 %; at 20 %: 3 runs, 2 inside (|dE|<=20, |dD|<=5)
    rows.append(dict(date="d1", controller="mpc-ns", spot=False, error_pct=0.0, pattern=0, ener_tot_kwh=100.0,
                     disc_pct_pooled=2.0))
    for e, d in [(110.0, 6.0), (121.0, 2.0), (95.0, 7.0)]:
        rows.append(dict(date="d1", controller="mpc-ns", spot=False, error_pct=20.0, pattern=0, ener_tot_kwh=e,
                         disc_pct_pooled=d))
    rob = robustness_table(pd.DataFrame(rows))
    r = rob.iloc[0]
    assert r["strategy"] == "mpc-ns" and r["error_pct"] == 20.0
    assert r["robust_mean_pct"] == pytest.approx(200.0 / 3)
    assert r["inside_pct"] == pytest.approx(200.0 / 3)


def test_campaign_runs_and_resumes(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('[run]\nname = "b"\nstart_date = 2016-01-15\nduration_h = 1.0\nseed = 3\nseason = "winter"\n'
                    '[weather]\nsource = "kitchener-waterloo-2016-01"\n[occupancy]\nsource = "bundled"\n'
                    '[controller]\nkind = "schedule"\n')
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nname = "tiny"\nbase = "base.toml"\ndates = [2016-01-12]\n'
                    'controllers = ["schedule"]\nerror_pct = [0, 20]\npatterns = 2\nworkers = 1\n')
    c = load_campaign(camp)
    assert len(c.runs) == 3
    t1 = run_campaign(c, tmp_path / "out", progress=False)
    assert len(t1) == 3 and set(t1["error_pct"]) == {0.0, 20.0}
    mtimes = {p: p.stat().st_mtime for p in (tmp_path / "out").rglob("run.mcap")}
    t2 = run_campaign(c, tmp_path / "out", progress=False)      # resumes: nothing re-run
    assert {p: p.stat().st_mtime for p in (tmp_path / "out").rglob("run.mcap")} == mtimes
    pd.testing.assert_frame_equal(t1[["key", "ener_tot_kwh"]], t2[["key", "ener_tot_kwh"]])


def test_claims_on_hand_made_tables():
    from thermalsim.campaign.claims import claims_markdown, evaluate_claims

    def table(season_energy: float) -> pd.DataFrame:
        rows = []
        for ctrl, spot, e0, d0, spread in [("schedule", False, 1.5, 60.0, 0.0), ("reactive", False, 1.4, 55.0, 0.0),
                                          ("mpc-ns", False, 1.0, 5.0, 30.0), ("mpc-sa", True, 0.8, 2.0, 2.0)]:
            rows.append(dict(date="d1", controller=ctrl, spot=spot, error_pct=0.0, pattern=0,
                             ener_tot_kwh=e0 * season_energy, disc_pct_pooled=d0, disc_pct_pooled_tol001=d0))
            for level, scale in ((5.0, 0.2), (20.0, 1.0)):
                for k in range(3):
                    rows.append(dict(date="d1", controller=ctrl, spot=spot, error_pct=level, pattern=k,
                                     ener_tot_kwh=e0 * season_energy + scale * spread * k,
                                     disc_pct_pooled=d0 + scale * spread * k / 3, disc_pct_pooled_tol001=d0))
        return pd.DataFrame(rows)

    claims = evaluate_claims(table(100.0), table(50.0))
    verdicts = {(c.number, c.paper[:9]): c.verdict for c in claims}
    assert next(c for c in claims if c.number == 1).verdict == "agrees"
    assert all(c.verdict == "agrees" for c in claims if c.number == 3)
    md = claims_markdown(claims)
    assert md.startswith("| # | paper |") and "agrees" in md and len(verdicts) >= 6
