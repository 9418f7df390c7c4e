"""A malformed or too-short series fails with a clear message: file, column, lines."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thermalsim.calibrate import CalibrationDataError, load_mapping, load_series, mapping_from_dict
from thermalsim.calibrate.__main__ import main as calibrate_main

HEADER = "time,room,outdoor,supply,return"


def _rows(n_days: int = 7, step_h: int = 1) -> list[str]:
    rows = []
    rng = np.random.default_rng(0)
    for d in range(n_days):
        for h in range(0, 24, step_h):
            rows.append(f"2025-03-{d + 1:02d} {h:02d}:00:00,{21 + rng.normal(0, .2):.3f},{5 + rng.normal(0, 2):.2f},"
                        f"{35 + rng.normal(0, 3):.2f},{25 + rng.normal(0, 1):.2f}")
    return rows


def _write(tmp: Path, rows: list[str], header: str = HEADER, **mapping_extra: str) -> Path:
    (tmp / "room.csv").write_text("\n".join([header] + rows) + "\n", encoding="utf-8")
    extra = "".join(f"{k} = {v}\n" for k, v in mapping_extra.items())
    m = tmp / "room.mapping.toml"
    m.write_text('[csv]\npath = "room.csv"\ntimestamp_column = "time"\ntime_step_s = 3600\n' + extra +
                 '[room_temperature]\ncolumn = "room"\nunit = "degC"\n'
                 '[outdoor_temperature]\ncolumn = "outdoor"\nunit = "degC"\n'
                 '[heating]\nkind = "water-delta-t"\ncolumns = ["supply", "return"]\nunit = "degC"\n', encoding="utf-8")
    return m


def _err(m: Path, min_days: int = 6) -> CalibrationDataError:
    with pytest.raises(CalibrationDataError) as ei:
        load_series(load_mapping(m), min_days=min_days)
    return ei.value


def test_good_file_loads(tmp_path: Path) -> None:
    d = load_series(load_mapping(_write(tmp_path, _rows())), min_days=6)
    assert d.n_days == 7 and d.n_per_day == 24 and not d.dropped


def test_missing_column_is_named_with_a_suggestion(tmp_path: Path) -> None:
    e = _err(_write(tmp_path, _rows(), header="time,room_temp,outdoor,supply,return"))
    assert e.column == "room" and "room.csv" in str(e) and "not found" in str(e) and "room_temp" in str(e)


def test_non_numeric_values_name_column_and_lines(tmp_path: Path) -> None:
    rows = _rows()
    for i in (10, 40):
        parts = rows[i].split(",")
        parts[2] = "n/a?" if i == 10 else "12x"
        rows[i] = ",".join(parts)
    e = _err(_write(tmp_path, rows))
    assert e.column == "outdoor" and e.lines == (12, 42)          # header = line 1, data row i = line i + 2
    assert "non-numeric" in str(e) and "lines 12, 42" in str(e) and "'n/a?'" in str(e)


def test_non_monotonic_timestamps_name_the_lines(tmp_path: Path) -> None:
    rows = _rows()
    rows[30], rows[31] = rows[31], rows[30]
    e = _err(_write(tmp_path, rows))
    assert e.column == "time" and "strictly increasing" in str(e) and 33 in e.lines


def test_duplicate_timestamps(tmp_path: Path) -> None:
    rows = _rows()
    rows.insert(20, rows[19])
    e = _err(_write(tmp_path, rows))
    assert "duplicate" in str(e) and e.lines == (22,)


def test_irregular_step_names_the_lines(tmp_path: Path) -> None:
    rows = _rows()
    rows[50] = rows[50].replace(":00:00", ":20:00", 1)
    e = _err(_write(tmp_path, rows))
    assert e.column == "time" and "not a multiple of time_step_s = 3600 s" in str(e) and 52 in e.lines


def test_unparsable_timestamp(tmp_path: Path) -> None:
    rows = _rows()
    rows[7] = "yesterday" + rows[7][19:]
    e = _err(_write(tmp_path, rows))
    assert e.column == "time" and e.lines == (9,) and "'yesterday'" in str(e)


def test_long_nan_run_drops_days_and_too_few_days_fail_naming_rows(tmp_path: Path) -> None:
    rows = _rows()
    for i in range(30, 80):                           # 50 h without a room temperature
        parts = rows[i].split(",")
        parts[1] = ""
        rows[i] = ",".join(parts)
    m = _write(tmp_path, rows)
    d = load_series(load_mapping(m), min_days=4)       # days 2-4 dropped, 4 remain
    assert d.n_days == 4 and [x for x, _ in d.dropped] == ["2025-03-02", "2025-03-03", "2025-03-04"]
    assert "'room' missing" in d.dropped[0][1] and "lines 32-49" in d.dropped[0][1]
    e = _err(m, min_days=6)
    assert e.column == "room" and "only 4 usable day(s) of 7, need at least 6" in str(e)
    assert "2025-03-02" in str(e) and "lines 32-49" in str(e)


def test_short_gap_is_interpolated(tmp_path: Path) -> None:
    rows = _rows()
    parts = rows[30].split(",")
    parts[1] = "NaN"
    rows[30] = ",".join(parts)
    d = load_series(load_mapping(_write(tmp_path, rows)), min_days=6)
    assert d.n_days == 7 and np.isfinite(d.t_room_c).all()


def test_too_short_series(tmp_path: Path) -> None:
    e = _err(_write(tmp_path, _rows(n_days=2)))
    assert "only 2 usable day(s)" in str(e) and "p + 1" in str(e)
    e = _err(_write(tmp_path, _rows(n_days=1)[:1]))
    assert "too short" in str(e)


def test_missing_rows_become_gaps(tmp_path: Path) -> None:
    rows = _rows()
    del rows[60:66]                                    # 6 hours missing from the file
    d = load_series(load_mapping(_write(tmp_path, rows, max_gap_s="3600")), min_days=6)
    assert d.dropped and "rows missing from the file after line 61" in d.dropped[0][1]


def test_ragged_row_names_the_line(tmp_path: Path) -> None:
    rows = _rows()
    rows[5] += ",99"
    e = _err(_write(tmp_path, rows))
    assert "malformed CSV" in str(e) and "line 7" in str(e) and "room.csv" in str(e)


def test_mapping_errors_name_the_field(tmp_path: Path) -> None:
    base = {"csv": {"path": "x.csv", "timestamp_column": "t", "time_step_s": 900},
            "room_temperature": {"column": "r"}, "outdoor_temperature": {"column": "o", "unit": "degC"},
            "heating": {"kind": "water-delta-t", "columns": ["s"]}}
    with pytest.raises(CalibrationDataError, match=r"room_temperature.unit': is required"):
        mapping_from_dict(base, "m.toml")
    base["room_temperature"]["unit"] = "celsius"
    with pytest.raises(CalibrationDataError, match="unknown unit 'celsius'"):
        mapping_from_dict(base, "m.toml")
    base["room_temperature"]["unit"] = "degC"
    with pytest.raises(CalibrationDataError, match=r"needs exactly 2 columns \[supply, return\]"):
        mapping_from_dict(base, "m.toml")
    base["heating"] = {"kind": "boiler"}
    with pytest.raises(CalibrationDataError, match="unknown kind 'boiler'"):
        mapping_from_dict(base, "m.toml")
    base["heating"] = {"kind": "none"}
    base["csv"]["time_step_s"] = 7
    with pytest.raises(CalibrationDataError, match="divide one day"):
        mapping_from_dict(base, "m.toml")


def test_cli_prints_the_error_and_exits_non_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = _rows()
    parts = rows[5].split(",")
    parts[1] = "abc"
    rows[5] = ",".join(parts)
    m = _write(tmp_path, rows)
    code = calibrate_main(["--mapping", str(m), "--out", str(tmp_path / "out"), "--no-progress", "--log-level", "ERROR"])
    err = capsys.readouterr().err
    assert code == 2 and "error:" in err and "room.csv" in err and "column 'room'" in err and "line 7" in err
    assert not (tmp_path / "out").exists()
    # a declared step finer than the file's (15 min on hourly data) is refused, not interpolated
    code = calibrate_main(["--csv", str(tmp_path / "room.csv"), "--timestamp-col", "time", "--room-col", "room",
                           "--outdoor-col", "outdoor", "--time-step-s", "900", "--out", str(tmp_path / "out2"),
                           "--log-level", "ERROR"])
    err = capsys.readouterr().err
    assert code == 2 and "time_step_s = 900 s" in err and "3600 s apart" in err and "--time-step-s" in err
    assert not (tmp_path / "out2").exists()
