"""Must show 2: the bad-input table of issue 13, one test per row.

Each row runs the command as a user does (``python -m thermalsim ...`` in a subprocess) and
checks: the exit code of docs/exit-codes.md, a message naming the file and the field (or the
line), no Python traceback, and nothing left behind that looks like a result.
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from thermalsim.exitcodes import ExitCode

GOOD = """
[run]
name = "bad-input"
start_date = 2016-01-15
duration_h = 1.0
season = "winter"
seed = 3
[weather]
source = "kitchener-waterloo-2016-01"
[controller]
kind = "schedule"
"""


def cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "thermalsim", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    return proc


def scenario(tmp: Path, text: str = GOOD, name: str = "s.toml") -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def files_below(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file()] if folder.exists() else []


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real 30-min in-process recording (complete)."""
    from thermalsim.runtime.inprocess import run_inprocess
    from thermalsim.scenario import scenario_from_text

    tmp = tmp_path_factory.mktemp("rec")
    sc = scenario_from_text(GOOD.replace("duration_h = 1.0", "duration_h = 0.5"), tmp / "s.toml")
    return run_inprocess(sc, tmp / "run.mcap", progress=False)


# --------------------------------------------------------------------------- scenario inputs


def test_weather_path_that_does_not_exist(tmp_path):
    s = scenario(tmp_path, GOOD.replace('"kitchener-waterloo-2016-01"', '"no/such/weather.csv"'))
    for cmd in ("validate", "run"):
        proc = cli(cmd, str(s), "--out", str(tmp_path / "out"))
        assert proc.returncode == ExitCode.BAD_INPUT
        assert str(s) in proc.stderr and "weather.source" in proc.stderr and "no/such/weather.csv" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_unwritable_output_folder(tmp_path):
    """A folder that cannot be created (its parent is a file - this holds even as root, where
    permission bits do not): validate says so (it used to say OK) and run stops before starting."""
    (tmp_path / "blocker").write_text("a file, not a folder")
    out = tmp_path / "blocker" / "runs"
    s = scenario(tmp_path)
    for cmd in ("validate", "run"):
        proc = cli(cmd, str(s), "--out", str(out))
        assert proc.returncode == ExitCode.OUTPUT_ERROR, proc.stderr
        assert str(out) in proc.stderr and "blocker" in proc.stderr
    assert set(files_below(tmp_path)) == {tmp_path / "blocker", s}      # nothing was written


def test_unknown_mpc_option_stops_validate_and_run_before_any_process(tmp_path):
    s = scenario(tmp_path, GOOD.replace('kind = "schedule"', 'kind = "mpc-sa"\n[controller.options]\nhorizon_stpes = 72'))
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(s) in proc.stderr and "controller.options.horizon_stpes" in proc.stderr and "horizon_steps" in proc.stderr
    t0 = time.monotonic()
    proc = cli("run", str(s), "--out", str(tmp_path / "out"), "--no-progress")
    assert proc.returncode == ExitCode.BAD_INPUT and "controller.options.horizon_stpes" in proc.stderr
    assert time.monotonic() - t0 < 30                       # it used to run for 61 s and exit 130
    assert files_below(tmp_path / "out") == []              # no .interrupted.mcap, no logs


def test_options_given_to_a_controller_that_takes_none(tmp_path):
    s = scenario(tmp_path, GOOD.replace('kind = "schedule"', 'kind = "schedule"\n[controller.options]\nu_c = 18'))
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(s) in proc.stderr and "controller.options.u_c" in proc.stderr and "takes no options" in proc.stderr


def test_pattern_out_of_range_names_file_and_field(tmp_path):
    s = scenario(tmp_path, GOOD + "[occupancy]\nerror_pct = 10.0\npattern = 99\n")
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(s) in proc.stderr and "occupancy.pattern" in proc.stderr and "0..14" in proc.stderr


def test_occupancy_source_that_does_not_exist(tmp_path):
    s = scenario(tmp_path, GOOD + '[occupancy]\nsource = "mine/occupancy.csv"\n')
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(s) in proc.stderr and "occupancy.source" in proc.stderr and "mine/occupancy.csv" in proc.stderr


def test_binary_occupancy_file_names_the_file(tmp_path):
    occ = tmp_path / "occ.csv"
    occ.write_bytes(b"timestamp,space_id,occupied\n\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    s = scenario(tmp_path, GOOD + '[occupancy]\nsource = "occ.csv"\n')
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert f"{occ}:4:" in proc.stderr and "binary" in proc.stderr   # the NUL byte is on line 4 and "codec" not in proc.stderr


def test_non_utf8_occupancy_file_names_the_file_and_line(tmp_path):
    occ = tmp_path / "occ.csv"
    occ.write_bytes("timestamp,space_id,occupied\n2019-04-24 0:00,b\xfcro,0\n".encode("latin-1"))
    s = scenario(tmp_path, GOOD + '[occupancy]\nsource = "occ.csv"\n')
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert f"{occ}:2:" in proc.stderr and "not UTF-8" in proc.stderr and "0xfc" in proc.stderr


def test_utc_offsets_without_a_time_zone_are_refused_not_dropped(tmp_path):
    occ = tmp_path / "occ.csv"
    occ.write_text("timestamp,space_id,occupied\n2019-05-06T06:00:00Z,r1,1\n2019-05-06T06:05:00Z,r1,0\n")
    s = scenario(tmp_path, GOOD + '[occupancy]\nsource = "occ.csv"\n')
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert f"{occ}:2:" in proc.stderr and "occupancy.timezone" in proc.stderr and "never dropped" in proc.stderr


def test_hourly_source_with_a_gap_rule_shorter_than_the_sampling(tmp_path):
    from importlib import resources

    hourly = Path(str(resources.files("thermalsim") / "data" / "examples" / "own-occupancy" / "synthetic-pir-hourly.csv"))
    s = scenario(tmp_path, GOOD + f'[occupancy]\nsource = "{hourly}"\nmax_gap_s = 600\n')
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(hourly) in proc.stderr and "occupancy.max_gap_s" in proc.stderr and "3600 s" in proc.stderr
    ok = scenario(tmp_path, GOOD + f'[occupancy]\nsource = "{hourly}"\n', "ok.toml")   # default gap rule: loads
    assert cli("validate", str(ok)).returncode == ExitCode.OK


def test_too_few_candidates_prints_the_table_and_remedies(tmp_path):
    """Only the file's own strings (pool = "real"): a 10 % error cannot be matched on hourly data."""
    from importlib import resources

    hourly = Path(str(resources.files("thermalsim") / "data" / "examples" / "own-occupancy" / "synthetic-pir-hourly.csv"))
    s = scenario(tmp_path, GOOD + f'[occupancy]\nsource = "{hourly}"\nerror_pct = 10.0\npool = "real"\n')
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert "no real string can be 10 +/- 1 % away" in proc.stdout          # the table says why, before the error
    assert "0 pool string(s) at 10 % ± 1 pp" in proc.stderr and "occupancy.pool_generated" in proc.stderr
    assert "occupancy.replace" in proc.stderr


def test_unknown_scenario_key_replace_typo(tmp_path):
    s = scenario(tmp_path, GOOD + "[occupancy]\nreplac = true\n")
    proc = cli("validate", str(s))
    assert proc.returncode == ExitCode.BAD_INPUT and "occupancy.replac" in proc.stderr and "'replace'" in proc.stderr


def test_missing_scenario_file(tmp_path):
    proc = cli("validate", str(tmp_path / "nope.toml"))
    assert proc.returncode == ExitCode.BAD_INPUT and "nope.toml" in proc.stderr


# --------------------------------------------------------------------------- recordings


def test_export_json_to_an_unwritable_target(tmp_path, recording):
    (tmp_path / "blocker").write_text("a file")
    target = tmp_path / "blocker" / "out.mcap"
    proc = cli("export-json", str(recording), str(target))
    assert proc.returncode == ExitCode.OUTPUT_ERROR and str(target) in proc.stderr


def test_export_json_of_a_zero_byte_file(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    proc = cli("export-json", str(empty), str(tmp_path / "out.mcap"))
    assert proc.returncode == ExitCode.BAD_INPUT and str(empty) in proc.stderr and "empty file" in proc.stderr
    assert not (tmp_path / "out.mcap").exists() and "wrote" not in proc.stdout


def test_replay_of_a_half_truncated_recording_needs_the_flag(tmp_path, recording):
    cut = tmp_path / "cut.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    proc = cli("replay", str(cut), "--out", str(tmp_path / "r"))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(cut) in proc.stderr and "incomplete recording" in proc.stderr and "--allow-incomplete" in proc.stderr
    assert not (tmp_path / "r" / "kpis.json").exists()
    proc = cli("replay", str(cut), "--out", str(tmp_path / "r"), "--allow-incomplete")
    assert proc.returncode == ExitCode.OK and "incomplete recording" in proc.stderr
    import json
    assert json.loads((tmp_path / "r" / "kpis.json").read_text())["complete"] is False
    proc = cli("export-json", str(cut), str(tmp_path / "x.mcap"))
    assert proc.returncode == ExitCode.BAD_INPUT and "--allow-incomplete" in proc.stderr


def test_replay_of_a_file_that_is_not_mcap(tmp_path):
    junk = tmp_path / "notes.mcap"
    junk.write_text("hello")
    proc = cli("replay", str(junk))
    assert proc.returncode == ExitCode.BAD_INPUT and str(junk) in proc.stderr and "not an MCAP" in proc.stderr


# --------------------------------------------------------------------------- campaigns


def test_spot_with_naming_an_unknown_controller(tmp_path):
    c = tmp_path / "c.toml"
    c.write_text('[campaign]\nname = "c"\nbase = "winter-day"\ndates = [2016-01-15]\ncontrollers = ["schedule"]\n'
                 'spot_with = ["mpc-sa", "mpc-xx"]\n')
    proc = cli("sweep", str(c), "--dry-run")
    assert proc.returncode == ExitCode.BAD_INPUT and str(c) in proc.stderr and "campaign.spot_with" in proc.stderr


# --------------------------------------------------------------------------- calibration


def _room_csv(tmp: Path, stamps: list[str], header: str = "time") -> Path:
    import numpy as np

    rng = np.random.default_rng(0)
    rows = [f"{header},room,outdoor"] + [f"{t},{21 + rng.normal(0, .2):.3f},{5 + rng.normal(0, 2):.2f}" for t in stamps]
    p = tmp / "room.csv"
    p.write_text("\n".join(rows) + "\n")
    return p


def _hours(n_days: int, fmt: str) -> list[str]:
    import datetime as dt

    t0 = dt.datetime(2025, 3, 3)
    return [(t0 + dt.timedelta(hours=h)).strftime(fmt) for h in range(24 * n_days)]


def test_calibration_utc_offsets_without_a_time_zone(tmp_path):
    csv = _room_csv(tmp_path, _hours(7, "%Y-%m-%dT%H:%M:%S+00:00"))
    proc = cli("calibrate", "--csv", str(csv), "--room-col", "room", "--outdoor-col", "outdoor",
               "--heating-kind", "none", "--out", str(tmp_path / "out"))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(csv) in proc.stderr and "csv.timezone" in proc.stderr and "--timezone" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_calibration_time_step_finer_than_the_hourly_file(tmp_path):
    csv = _room_csv(tmp_path, _hours(7, "%Y-%m-%d %H:%M"))
    proc = cli("calibrate", "--csv", str(csv), "--room-col", "room", "--outdoor-col", "outdoor",
               "--heating-kind", "none", "--time-step-s", "900", "--out", str(tmp_path / "out"))
    assert proc.returncode == ExitCode.BAD_INPUT
    assert str(csv) in proc.stderr and "time_step_s = 900 s" in proc.stderr and "3600 s apart" in proc.stderr


def test_calibration_bad_bound(tmp_path):
    csv = _room_csv(tmp_path, _hours(7, "%Y-%m-%d %H:%M"))
    proc = cli("calibrate", "--csv", str(csv), "--room-col", "room", "--outdoor-col", "outdoor",
               "--heating-kind", "none", "--bound", "alpha_ex_kw_k=5:1", "--out", str(tmp_path / "out"))
    assert proc.returncode == ExitCode.BAD_INPUT and "--bound.alpha_ex_kw_k" in proc.stderr and "lower < upper" in proc.stderr


# --------------------------------------------------------------------------- the command line itself


def test_unknown_log_level_is_a_usage_error(tmp_path):
    proc = cli("validate", "winter-day", "--log-level", "LOUD")
    assert proc.returncode == 2 and "--log-level" in proc.stderr and "LOUD" in proc.stderr


def test_an_internal_error_is_one_line_and_exit_1(monkeypatch, capsys):
    """The last line of defence: a bug becomes one line naming the exception, exit 1, no traceback."""
    import thermalsim.cli as cli_mod

    def broken(args):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(cli_mod, "cmd_validate", broken)
    assert cli_mod.main(["validate", "winter-day"]) == ExitCode.FAULT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (RuntimeError: simulated bug)" in err and "Traceback" not in err
