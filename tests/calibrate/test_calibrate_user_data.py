"""A user's measured room: bounds settable and parameters at a bound flagged, the sampling step
detected and printed right, UTC offsets converted, an unnamed timestamp column.

Data: the plant's own Eq. 1 at 30 s (calibrate_synth.generate; C = 3000 kJ/K, alpha_ex = 0.06
kW/K, g = rho sigma v = 0.0483 kW/K), sampled every 15 min with 0.05 K noise.
"""
from __future__ import annotations

import datetime as dt
import zoneinfo
from pathlib import Path

import numpy as np
import pytest

from calibrate_synth import TRUE_PARAMS, generate, write_csv_and_mapping
from thermalsim.calibrate import ModelSpec, fit, load_mapping, load_series
from thermalsim.calibrate.__main__ import main as calibrate_main
from thermalsim.calibrate.errors import CalibrationDataError
from thermalsim.calibrate.mapping import mapping_from_dict
from thermalsim.calibrate.pipeline import CalibrationOptions, run_calibration


@pytest.fixture(scope="module")
def series() -> dict[str, np.ndarray]:
    return generate(n_days=7, noise_k=0.05, seed=3)


def _mapping(tmp: Path, s: dict[str, np.ndarray], extra_csv: str = "", bounds: str = "") -> Path:
    m = write_csv_and_mapping(tmp, s)
    text = m.read_text().replace("time_step_s = 900\n", extra_csv)
    m.write_text(text + (f"\n[bounds]\n{bounds}\n" if bounds else ""))
    return m


def test_sampling_step_is_detected_when_not_declared(tmp_path, series):
    data = load_series(load_mapping(_mapping(tmp_path, series)), min_days=6)
    assert data.step_detected and data.file_step_s == 900 and data.step_s == 900


def test_a_parameter_pushed_onto_a_bound_is_flagged_never_identifiable(tmp_path, series):
    """C's true value is 3000 kJ/K; with C bounded to [300, 1000] the fit ends on the upper bound."""
    m = load_mapping(_mapping(tmp_path, series, bounds="c_room_kj_k = [300.0, 1000.0]"))
    assert m.bounds == {"c_room_kj_k": (300.0, 1000.0)}
    out = run_calibration(m, None, CalibrationOptions(p=5, n_folds=2, n_boot=0, two_region=False,
                                                      compare_solar=False,
                                                      fixed={"alpha_ex_kw_k": TRUE_PARAMS.alpha_ex_kw_k}))
    e = out.fit.estimate("c_room_kj_k")
    assert e.at_bound and e.value == 1000.0 and e.upper == 1000.0 and e.bound_side == "upper"
    assert e.status == "at upper bound" and not e.identifiable
    # unbounded (default box up to 1e7 kJ/K) the same data give the true value
    free = fit(load_series(load_mapping(_mapping(tmp_path, series)), min_days=6),
               ModelSpec.for_data(load_series(load_mapping(_mapping(tmp_path, series)), min_days=6),
                                  fixed={"alpha_ex_kw_k": TRUE_PARAMS.alpha_ex_kw_k}))
    assert free.estimate("c_room_kj_k").value == pytest.approx(3000.0, rel=0.03)
    assert free.estimate("c_room_kj_k").status == "identifiable"


def test_cli_bound_flag_report_and_hourly_step_label(tmp_path, series, capsys):
    """Hourly data (every 4th sample), bound from the command line: the report names the bound and the
    step ("one-step-ahead (1-h)", not 15-min)."""
    keep = np.arange(0, series["t"].size, 4)
    hourly = {k: v[keep] for k, v in series.items()}
    m = _mapping(tmp_path, hourly)
    code = calibrate_main(["--mapping", str(m), "--out", str(tmp_path / "out"), "--folds", "2", "--bootstrap", "0",
                           "--no-two-region", "--fix", f"alpha_ex_kw_k={TRUE_PARAMS.alpha_ex_kw_k}",
                           "--bound", "c_room_kj_k=300:1000", "--no-progress", "--log-level", "ERROR"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "sampled every 3600 s (detected from the timestamps)" in cap.out
    assert "one-step-ahead (1-h)" in cap.out and "15-min" not in cap.out
    assert "[at upper bound]" in cap.out
    assert "c_room_kj_k is at its upper bound 1000 kJ/K" in cap.err and "--bound c_room_kj_k=LO:HI" in cap.err
    report = (tmp_path / "out" / "report.md").read_text()
    assert "one-step-ahead (1-h)" in report and "**Parameters at a bound:**" in report
    # the lower bound is raised to tau (alpha_ex_max + g_max) = 30 s x (2 + 10) kW/K = 360 kJ/K (Euler monotone)
    assert "| `c_room_kj_k` | 1000 | kJ/K | [360, 1000] |" in report


def test_utc_offsets_are_converted_to_the_buildings_time(tmp_path, series):
    """Timestamps written in UTC for a room in Europe/Copenhagen (CET in January, UTC+1): converted,
    the days are the local days again and the data equal the naive-local file's."""
    naive = load_series(load_mapping(_mapping(tmp_path, series)), min_days=6)
    csv = tmp_path / "synthetic.csv"
    lines = csv.read_text().splitlines()
    zone = zoneinfo.ZoneInfo("Europe/Copenhagen")
    out = [lines[0]]
    for row in lines[1:]:
        stamp, rest = row.split(",", 1)
        local = dt.datetime.fromisoformat(stamp).replace(tzinfo=zone)
        out.append(f"{local.astimezone(dt.timezone.utc):%Y-%m-%dT%H:%M:%S}Z,{rest}")
    csv.write_text("\n".join(out) + "\n")
    m = _mapping(tmp_path.joinpath(), series, extra_csv="")
    csv.write_text("\n".join(out) + "\n")                       # _mapping rewrote the CSV; put the UTC one back
    with pytest.raises(CalibrationDataError, match="csv.timezone"):
        load_series(load_mapping(m), min_days=6)
    m.write_text(m.read_text().replace('[csv]\n', '[csv]\ntimezone = "Europe/Copenhagen"\n'))
    conv = load_series(load_mapping(m), min_days=6)
    assert conv.day_labels == naive.day_labels
    np.testing.assert_array_equal(conv.t_room_c, naive.t_room_c)


def test_timestamp_column_with_an_empty_header(tmp_path, series):
    m = _mapping(tmp_path, series)
    csv = tmp_path / "synthetic.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0].replace("time,", ",", 1)] + lines[1:]) + "\n")   # pandas index export
    for ts in ('timestamp_column = ""\n', ""):                  # explicit "" or not given: the first column
        m.write_text(m.read_text().replace('timestamp_column = "time"\n', ts).replace('timestamp_column = ""\n', ts))
        data = load_series(load_mapping(m), min_days=6)
        assert data.n_days == 7


def test_mapping_bounds_and_unknown_keys_are_checked():
    base = {"csv": {"path": "x.csv"}, "room_temperature": {"column": "r", "unit": "degC"},
            "outdoor_temperature": {"column": "o", "unit": "degC"}, "heating": {"kind": "none"}}
    with pytest.raises(CalibrationDataError, match="bounds.alpha_ex"):
        mapping_from_dict({**base, "bounds": {"alpha_ex": [0, 1]}}, "m.toml")
    with pytest.raises(CalibrationDataError, match="lower < upper"):
        mapping_from_dict({**base, "bounds": {"alpha_ex_kw_k": [2.0, 1.0]}}, "m.toml")
    with pytest.raises(CalibrationDataError, match="csv.time_stepp_s"):
        mapping_from_dict({**base, "csv": {"path": "x.csv", "time_stepp_s": 900}}, "m.toml")
    with pytest.raises(CalibrationDataError, match="csv.timezone"):
        mapping_from_dict({**base, "csv": {"path": "x.csv", "timezone": "Mars/Base"}}, "m.toml")
