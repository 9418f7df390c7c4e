"""Must show 1: a 10 % occupancy-error day on a user's own data, from a scenario file alone.

The inputs are the SYNTHETIC example files shipped in thermalsim/data/examples/own-occupancy
(made for these tests by tools/make_example_occupancy.py, labelled so in README.md there): a
5-min presence file, an hourly PIR file with timestamps without zero padding, and a 15-min
file with UTC offsets. Each scenario there is run as a user would; the recording alone must
show the injected error (paper §4.2: normalised Hamming distance of the actual and predicted
30-s strings) at 10 % within the scenario's tolerance, and where the strings came from.
"""
from __future__ import annotations

import re
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from thermalsim.recording.reader import decoded_messages, load_run
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario

EXAMPLES = Path(str(resources.files("thermalsim") / "data" / "examples" / "own-occupancy"))
CASES = {
    "presence-5min": "synthetic-presence-5min.csv",
    "pir-hourly": "synthetic-pir-hourly.csv",
    "presence-15min-utc": "synthetic-presence-15min-utc.csv",
}


def _day_plan(path: Path):
    plans = [m for topic, m in decoded_messages(path) if topic.endswith("occupancy/day-plan")]
    assert len(plans) == 1
    return plans[0]


@pytest.mark.parametrize("case", sorted(CASES))
def test_10pct_error_day_on_own_data_from_the_scenario_alone(case, tmp_path):
    sc = load_scenario(EXAMPLES / f"synthetic-{case}-10pct.toml")
    assert sc.occupancy_error_pct == 10.0 and sc.occupancy_source.endswith(CASES[case])
    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    run = load_run(path)
    assert run.complete and run.n_ticks == 2880
    plan = _day_plan(path)
    predicted = np.array(plan.predicted, dtype=np.uint8)                  # (rooms, 2880)
    error_pct = (predicted != run.occupied.T).mean(axis=1) * 100.0        # recomputed from the recording
    np.testing.assert_allclose(error_pct, plan.achieved_error_pct, atol=1e-9)
    assert np.all(np.abs(error_pct - 10.0) <= sc.occupancy_tolerance_pct)
    # the actual occupancy is the user's file; every prediction is a pool string with provenance
    assert all(CASES[case] in src for src in plan.actual_source)
    assert all(src.startswith("generated:") or CASES[case] in src for src in plan.predicted_source)
    assert all(f"calibrated on {CASES[case]}" in src for src in plan.predicted_source if src.startswith("generated:"))
    if case == "pir-hourly":
        # hourly strings differ in whole hours: real-to-real distances are multiples of 1/24 = 4.17 %,
        # so 10 +/- 1 % can only be met by generated 30-s strings (labelled, with their seed)
        assert all(src.startswith("generated:page2008-perday calibrated on synthetic-pir-hourly.csv") and "seed=" in src
                   for src in plan.predicted_source)


def test_offsets_are_converted_to_the_buildings_local_time():
    """The UTC file was written from local Brussels times (CEST, UTC+2): converted, the office day
    starts around 08:30 local; dropped offsets would put it around 06:30."""
    from thermalsim.occupancy.generator import day_statistics
    from thermalsim.occupancy.setup import source_days

    sc = load_scenario(EXAMPLES / "synthetic-presence-15min-utc-10pct.toml")
    real = source_days(sc).real
    arrival = day_statistics(np.stack([d.bits for d in real]))["arrival_h"]
    assert 8.0 <= float(np.nanmean(arrival)) <= 9.2
    assert {d.date.isoformat() for d in real} >= {"2019-05-06", "2019-05-17"}   # whole local days
    assert all(d.sampling_period_s == 900 for d in real)


def test_validate_reports_candidates_and_the_hourly_granularity():
    """`thermalsim validate` (a subprocess, as a user runs it) on the hourly example: per level, how
    many days have enough candidates, and that 10 % and 15 % cannot be real-to-real distances."""
    proc = subprocess.run([sys.executable, "-m", "thermalsim", "validate",
                           str(EXAMPLES / "synthetic-pir-hourly-10pct.toml")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "sampled every 1 h" in out and "steps of 4.17 %" in out
    lines = {m.group(1): ln for ln in out.splitlines() if (m := re.match(r"\s*(\d+)%\s", ln))}
    assert "no real string can be 10 +/- 1 % away (nearest steps 8.33, 12.50 %)" in lines["10"]
    assert "no real string can be 15 +/- 1 % away" in lines["15"]
    assert "no real string can be" not in lines["5"] and "no real string can be" not in lines["20"]
    assert "injection   10 % pattern 4: every (day, room) has its prediction" in out
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
@pytest.mark.multiprocess
def test_own_data_day_multi_process_equals_in_process(tmp_path):
    """`thermalsim run` (every service its own process over Zenoh) on the UTC example gives the
    byte-identical recording of the in-process run."""
    scenario = EXAMPLES / "synthetic-presence-15min-utc-10pct.toml"
    proc = subprocess.run([sys.executable, "-m", "thermalsim", "run", str(scenario), "--out", str(tmp_path / "mp"),
                           "--no-progress"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "11 processes" in proc.stdout and "mean 10." in proc.stdout
    sc = load_scenario(scenario)
    a = run_inprocess(sc, tmp_path / "ip" / "run.mcap", progress=False)
    b = tmp_path / "mp" / f"{sc.run_id}.mcap"
    assert a.read_bytes() == b.read_bytes()
