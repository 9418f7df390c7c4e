"""Analyser on SYNTHETIC runs (tests/analysis/conftest.py): time series, ISO PMV, plot, report."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from pythermalcomfort.models import pmv_ppd_iso

from thermalsim.analysis import (
    iso_discomfort_kpis, iso_pmv_series, plot_run, report, run_kpis, timeseries_frame, write_timeseries,
)
from thermalsim.metrics import compute_kpis


def test_timeseries_csv_and_parquet_round_trip(synthetic_winter_run, tmp_path):
    run = synthetic_winter_run
    assert run.metadata["synthetic"] is True
    csv = pd.read_csv(write_timeseries(run, tmp_path / "ts.csv"))
    pq = pd.read_parquet(write_timeseries(run, tmp_path / "ts.parquet"))
    for frame in (csv, pq):
        assert len(frame) == run.n_ticks
        assert frame["time"].iloc[0] == "2016-01-15T00:00:00" and frame["time"].iloc[1] == "2016-01-15T00:00:30"
        assert frame["time"].iloc[-1] == "2016-01-15T23:59:30"
        for col in ("t_out_c", "power_kw", "heating_kw", "cooling_kw", "fan_kw", "spot_heater_kw",
                    "supply_temp_c", "recirc_fraction", "flow_total_m3_s", "room3_t_oc_c", "room3_t_un_c",
                    "room3_pmv", "room3_occupied", "room3_fan_speed_m_s", "room3_heater_duty", "room3_flow_m3_s"):
            assert col in frame.columns, col
        np.testing.assert_allclose(frame["room2_t_oc_c"], run.t_oc_c[:, 1], rtol=1e-15)
        np.testing.assert_allclose(frame["room2_pmv"], 0.2466 * run.t_oc_c[:, 1] - 1.4075 * run.fan_speed_m_s[:, 1]
                                   + 0.581 * run.fan_speed_m_s[:, 1] ** 2 - 5.4668, rtol=1e-12)
        np.testing.assert_allclose(frame["flow_total_m3_s"], run.room_flow_m3_s.sum(axis=1))
        np.testing.assert_array_equal(frame["room1_occupied"], run.occupied[:, 0])
    with pytest.raises(ValueError, match="unknown time-series format"):
        write_timeseries(run, tmp_path / "ts.xlsx")


def test_iso_pmv_matches_pythermalcomfort_and_reports_nans(synthetic_summer_run):
    run = synthetic_summer_run
    iso = iso_pmv_series(run)
    a = iso.assumptions
    assert (a.met, a.clo, a.rh_pct, a.tr_c, a.still_air_m_s) == (1.1, 0.5, 50.0, None, 0.1)  # summer clo 0.5
    k, r = 600, 0   # one sample, recomputed directly with the stated assumptions
    v = max(run.fan_speed_m_s[k, r], 0.1) + 0.3 * (1.1 - 1.0)
    direct = pmv_ppd_iso(tdb=run.t_oc_c[k, r], tr=run.t_oc_c[k, r], vr=v, rh=50, met=1.1, clo=0.5,
                         round_output=False).pmv
    assert iso.pmv[k, r] == pytest.approx(float(direct), abs=1e-9)
    b = pmv_ppd_iso(tdb=[23.0, 25.0], tr=[23.0, 25.0], vr=0.13, rh=50, met=1.1, clo=0.5, round_output=False).pmv
    np.testing.assert_allclose([iso.pmv_low[0], iso.pmv_high[0]], b, atol=1e-9)
    assert iso_pmv_series(replace(run, season="winter")).assumptions.clo == 1.0

    # force samples outside the ISO limits: an occupied 9 degC sample and a 1.2 m/s fan
    t = run.t_oc_c.copy()
    fan = run.fan_speed_m_s.copy()
    occ_k = np.flatnonzero(run.occupied[:, 0])[:2]
    t[occ_k[0], 0] = 9.0
    fan[occ_k[1], 0] = 1.2
    bad = replace(run, t_oc_c=t, fan_speed_m_s=fan)
    iso_bad = iso_pmv_series(bad)
    assert np.isnan(iso_bad.pmv[occ_k, 0]).all()
    assert iso_bad.reasons["t_db"][occ_k[0], 0] and iso_bad.reasons["v_r"][occ_k[1], 0]
    kp, notes = iso_discomfort_kpis(bad, iso_bad)
    kp0, _ = iso_discomfort_kpis(run, iso)
    assert kp["iso_nan_occ_samples"] == kp0["iso_nan_occ_samples"] + 2
    assert "excluded" in notes["iso_nan_occ_samples"] and "t_db" in notes["iso_nan_occ_samples"]
    assert math.isnan(kp["disc_pct_iso_room5"]) and notes["disc_pct_iso_room5"] == "no occupied sample"


def test_iso_discomfort_by_hand_on_valid_samples(synthetic_winter_run):
    run = synthetic_winter_run
    iso = iso_pmv_series(run)
    kp, _ = iso_discomfort_kpis(run, iso)
    occ = run.occupied.astype(bool)
    valid = occ & ~np.isnan(iso.pmv)
    p = iso.pmv[valid]
    lo, hi = iso.pmv_low[0], iso.pmv_high[0]
    assert kp["disc_pct_iso_pooled"] == pytest.approx(100.0 * np.mean((p < lo) | (p > hi)))
    assert kp["disc_pct_iso_catb_pooled"] == pytest.approx(100.0 * np.mean(np.abs(p) > 0.5))
    assert kp["iso_nan_occ_samples"] == float((occ & np.isnan(iso.pmv)).sum())


def test_report_writes_kpis_timeseries_and_plot(synthetic_winter_run, tmp_path):
    run = synthetic_winter_run
    k = report(run, tmp_path / "out")
    files = {p.name for p in (tmp_path / "out").iterdir()}
    assert files == {"kpis.json", "timeseries.csv", "plot.png"}
    doc = json.loads((tmp_path / "out" / "kpis.json").read_text())
    assert doc["run_id"].startswith("synthetic-") and doc["version"] == 1 and doc["complete"] is True
    base = compute_kpis(run)
    for key, value in base.items():
        if math.isnan(value):
            assert doc["kpis"][key] is None and key in doc["notes"]
        else:
            assert doc["kpis"][key] == pytest.approx(value) and k[key] == pytest.approx(value)
    for key in ("disc_pct_iso_pooled", "disc_pct_iso_catb_pooled", "disc_pct_iso_room1", "iso_nan_occ_samples"):
        assert key in k and key in doc["kpis"]
    assert doc["units"]["ener_tot_kwh"] == "kWh" and doc["units"]["disc_pct_iso_pooled"] == "%"
    assert doc["assumptions"]["iso_pmv"]["met"] == 1.1 and doc["assumptions"]["iso_pmv"]["clo"] == 1.0
    assert doc["notes"]["disc_pct_room5"] == "no occupied sample"
    png = (tmp_path / "out" / "plot.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    ts = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert "room1_pmv_iso" in ts.columns and len(ts) == run.n_ticks
    report(run, tmp_path / "pq", timeseries_format="parquet")
    assert (tmp_path / "pq" / "timeseries.parquet").exists()


def test_plot_multi_day_and_incomplete(synthetic_run_factory, tmp_path):
    run = synthetic_run_factory("summer", days=2, start_date="2016-07-15")
    run.complete = False
    out = plot_run(run, tmp_path / "p.png", kpis=compute_kpis(run))
    assert out.stat().st_size > 50_000
    k, notes, assumptions, _ = run_kpis(run)
    assert "day1_disc_pct_pooled" in k and "day1_ener_tot_kwh" in k
    assert "complete" in notes and assumptions["warmup_days"] == 0
    assert timeseries_frame(run)["time"].iloc[2880] == "2016-07-16T00:00:00"
