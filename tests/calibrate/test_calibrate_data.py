"""Reading through a mapping: units, resampling, heating proxies."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thermalsim.calibrate import CalibrationDataError, example_mapping, load_mapping, load_series


def _csv(tmp: Path, n_days: int = 7, step_min: int = 15, room_unit: str = "K", resample: str = "") -> Path:
    rows = ["t;room_k;out_f;sup;ret;sp;sun"]
    n = n_days * 24 * 60 // step_min
    for i in range(n):
        ts = np.datetime64("2025-02-03T00:00") + np.timedelta64(i * step_min, "m")
        rows.append(f"{str(ts).replace('T', ' ')};{294.15 + (i % 2) * 0.1:.3f};{41 + 0 * i};40;30;21;{(i % 4) * 100}")
    (tmp / "r.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    m = tmp / "r.toml"
    m.write_text(f'[csv]\npath = "r.csv"\ntimestamp_column = "t"\ntime_step_s = {step_min * 60}\n{resample}'
                 f'[room_temperature]\ncolumn = "room_k"\nunit = "{room_unit}"\n'
                 '[outdoor_temperature]\ncolumn = "out_f"\nunit = "degF"\n'
                 '[heating]\nkind = "water-delta-t"\ncolumns = ["sup", "ret"]\nunit = "degC"\n'
                 '[solar]\ncolumn = "sun"\nunit = "W/m2"\n', encoding="utf-8")
    return m


def test_units_delimiter_and_resampling(tmp_path: Path) -> None:
    p = _csv(tmp_path, resample='resample_s = 1800\ndelimiter = ";"\n')
    d = load_series(load_mapping(p), min_days=2)
    assert d.step_s == 1800 and d.n_per_day == 48 and d.n_days == 7 and d.solar_enabled
    assert np.allclose(d.t_room_c, 21.05)                      # K -> degC, block mean of 21.0 and 21.1
    assert np.allclose(d.t_out_c, 5.0)                         # 41 degF
    assert np.allclose(d.heating_x, 10.0)                      # max(40 - 30, 0) K
    assert np.allclose(d.solar_kw_m2[0, :2], [0.05, 0.25])     # (0 + 100)/2, (200 + 300)/2 W/m2 -> kW/m2


def test_wrong_delimiter_is_reported_as_a_missing_column(tmp_path: Path) -> None:
    with pytest.raises(CalibrationDataError, match="not found in the file"):
        load_series(load_mapping(_csv(tmp_path)), min_days=2)


def test_example_mapping_is_documented() -> None:
    m = example_mapping()
    assert m.heating.kind == "water-delta-t" and m.heating.columns == ("Aqara_supply", "Aqara_return")
    assert m.time_step_s == 900 and not m.solar_enabled and m.solar is not None
    assert "max(Aqara_supply - Aqara_return, 0)" in m.heating.describe()
    assert m.with_solar(True).solar_enabled


def test_documented_mapping_snippet_is_valid() -> None:
    import tomllib

    from thermalsim.calibrate import mapping_from_dict

    doc = Path(__file__).resolve().parents[2] / "docs" / "calibration.md"
    if not doc.exists():
        pytest.skip("docs/calibration.md not present")
    text = doc.read_text(encoding="utf-8")
    snippet = text.split("```toml", 1)[1].split("```", 1)[0]
    m = mapping_from_dict(tomllib.loads(snippet), "docs/calibration.md", base_dir=Path("/nonexistent"))
    ex = example_mapping()
    assert (m.room_temperature, m.outdoor_temperature, m.heating, m.solar, m.time_step_s) == (
        ex.room_temperature, ex.outdoor_temperature, ex.heating, ex.solar, ex.time_step_s)
