"""The worked example: leave-5-days-out validation on the bundled buildingsysid-room.csv.

The fast runs here use 6 seeded folds and no bootstrap; the documented numbers
(docs/calibration.md) come from the default 30 folds: `python -m thermalsim.calibrate`.
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from thermalsim.building import load_building
from thermalsim.calibrate import (
    CalibrationOptions, ModelSpec, cross_validate, example_mapping, fit, load_series, run_calibration, select_folds,
)
from thermalsim.calibrate.__main__ import main as calibrate_main
from thermalsim.calibrate.mapping import bundled_data_dir

PAPER_RMSE_C = 1.52
SHARED = Path("/work/shared/data/thermal/buildingsysid-room.csv")


@pytest.fixture(scope="module")
def data():
    return load_series(example_mapping(), min_days=6)


def test_bundled_copy_is_unchanged_and_attributed() -> None:
    csv = bundled_data_dir() / "buildingsysid-room.csv"
    digest = hashlib.sha256(csv.read_bytes()).hexdigest()
    attribution = (bundled_data_dir() / "ATTRIBUTION.md").read_text(encoding="utf-8")
    assert digest in attribution and "MIT" in attribution and "michael666nan/buildingsysid" in attribution
    if SHARED.exists():
        assert SHARED.read_bytes() == csv.read_bytes()


def test_example_days_and_the_dropped_partial_day(data) -> None:
    assert data.n_days == 16 and data.day_labels[0] == "2025-03-09" and data.day_labels[-1] == "2025-03-24"
    (day, why), = data.dropped
    assert day == "2025-03-25" and "'Aqara_room' missing" in why and "lines 1579-1630" in why


def test_leave_5_days_out_rmse_is_reported(data) -> None:
    spec = ModelSpec.for_data(data)
    cv = cross_validate(data, spec, p=5, n_folds=6, seed=0)
    assert len(cv.folds) == 6 and all(len(f.validation) == 5 for f in cv.folds)
    print(f"\nleave-5-out (6 folds): RMSE {cv.mean_rmse_c:.3f} K (sigma {cv.sd_rmse_c:.3f}); "
          f"persistence {cv.persistence_mean_rmse_c:.3f} K; paper {PAPER_RMSE_C} K")
    assert math.isfinite(cv.mean_rmse_c) and cv.mean_rmse_c < PAPER_RMSE_C
    # measured (30 folds, docs/calibration.md): 0.61 K, no better than holding the initial temperature
    assert cv.mean_rmse_c == pytest.approx(cv.persistence_mean_rmse_c, abs=0.15)
    # training days are never validation days
    for f, val in zip(cv.folds, select_folds(16, 5, n_folds=6, seed=0)):
        assert f.validation == val


def test_one_step_ahead_error_is_small_and_says_nothing(data) -> None:
    r = fit(data, ModelSpec.for_data(data), uncertainty=False)
    assert r.one_step_rmse_c < 0.1 < 0.4 < r.rmse_c


def test_pipeline_writes_a_building_the_plant_loads(tmp_path: Path) -> None:
    opts = CalibrationOptions(n_folds=3, n_boot=2, compare_solar=False, two_region=True)
    out = run_calibration(example_mapping(), tmp_path, opts)
    b = load_building(tmp_path / "calibrated-building.toml")
    assert b.n_rooms == 1 and b.room_ids == ("room1",)
    p = b.room_params[0]
    assert p.c_room_kj_k == pytest.approx(out.fit.value("c_room_kj_k"), rel=1e-5)
    assert p.alpha_ex_kw_k == pytest.approx(0.048)
    assert p.q_oc_kw + p.q_ap_kw == pytest.approx(out.fit.value("q_load_kw"), abs=1e-9)
    assert p.c_oc_kj_k == 200.0 and p.alpha_in_kw_k == 0.1425     # two-region: not identifiable, paper kept
    for name in ("report.md", "parameters.csv", "folds.csv", "summary.json", "validation.png"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "Leave-5-out" in md and "NOT identifiable" in md and "persistence" in md
    assert (tmp_path / "validation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((tmp_path / "folds.csv").read_text().splitlines()) == 1 + 3


def test_cli_on_the_bundled_example(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = calibrate_main(["--out", str(tmp_path), "--folds", "3", "--bootstrap", "0", "--no-two-region",
                           "--no-compare-solar", "--no-progress", "--log-level", "WARNING"])
    out = capsys.readouterr().out
    assert code == 0 and "leave-5-out  RMSE" in out and "calibrated-building.toml" in out
    load_building(tmp_path / "calibrated-building.toml")


def test_add_parser_registers_calibrate() -> None:
    import argparse

    from thermalsim.calibrate.cli import add_parser, run

    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers(dest="command"))
    args = p.parse_args(["calibrate", "--folds", "7", "--exhaustive", "--fix", "c_room_kj_k=2000"])
    assert args.func is run and args.folds == 7 and args.exhaustive and args.fix == ["c_room_kj_k=2000"]


def test_select_folds() -> None:
    a = select_folds(16, 5, n_folds=30, seed=0)
    assert a == select_folds(16, 5, n_folds=30, seed=0) and len(set(a)) == 30
    assert a != select_folds(16, 5, n_folds=30, seed=1)
    assert all(list(f) == sorted(f) and len(set(f)) == 5 for f in a)
    assert len(select_folds(7, 5, n_folds=30)) == math.comb(7, 5)          # fewer combinations: all of them
    assert len(select_folds(9, 5, exhaustive=True)) == 126
    with pytest.raises(ValueError, match="1 <= p"):
        select_folds(5, 5)
    assert np.all(np.diff([f for f in select_folds(9, 5, exhaustive=True)], axis=0).any(axis=1))
