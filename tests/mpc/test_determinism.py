"""Same MPC scenario + seed => the same recording, whatever the machine's load (docs/causality.md).

Run A: in-process. Run B: the real services as separate OS processes over Zenoh, beside two
CPU-hogging processes (this machine has 2 cores). Every message outside the diagnostics topics
(``DIAGNOSTIC_PREFIXES``: the solve timings) must be byte-identical, and the diagnostics must be
there in both. Before the MPC counted its limits, a 20-s wall-clock budget stopped decisions
early on a loaded machine and the command notes carried milliseconds.
"""
from __future__ import annotations

import subprocess
import sys

import pytest

from thermalsim.deploy.launch import Launcher
from thermalsim.protocols.topics import DIAGNOSTIC_PREFIXES
from thermalsim.recording.reader import read_recording
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario


def _split(path, run_id: str):
    root = f"thermalsim/{run_id}/"
    data, diag = [], []
    for m in read_recording(path)[0]:
        suffix = m.topic[len(root):]
        (diag if suffix.startswith(DIAGNOSTIC_PREFIXES) else data).append((m.topic, m.log_time_ns, m.data))
    return data, diag


class CpuHogs:
    """Busy-looping processes, one per core, for the duration of a with-block."""

    def __init__(self, n: int = 2):
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "CpuHogs":
        self.procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(self.n)]
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait(timeout=10)


@pytest.mark.multiprocess
@pytest.mark.parametrize("season", ["summer", "winter"])     # winter: the SPOT heater's repaired start bases
def test_mpc_recording_is_identical_beside_a_cpu_hog_outside_diagnostics(make_scenario, tmp_path, season: str) -> None:
    path = make_scenario("mpc-det", season=season, hours=3.0, controller="mpc-sa", spot=True)
    sc = load_scenario(path)
    quiet = run_inprocess(sc, tmp_path / "quiet" / "run.mcap", progress=False)
    with CpuHogs():
        res = Launcher(sc, str(path), tmp_path / "loaded", progress=False).run()
    assert res.exit_code == 0, res.message
    a_data, a_diag = _split(quiet, sc.run_id)
    b_data, b_diag = _split(res.mcap_path, sc.run_id)
    assert len(a_data) == len(b_data) > 0
    assert a_data == b_data                                     # byte for byte, every non-diagnostic message
    assert len(a_diag) == len(b_diag) == 18                     # one timing per decision, in both runs
    commands = [d for t, _, d in a_data if t.endswith("/control/ahu")]
    assert len(commands) == 18


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["mpc-ns", "mpc-sa"])
def test_full_mpc_day_is_identical_beside_a_cpu_hog(make_scenario, tmp_path, kind: str) -> None:
    path = make_scenario(f"det-{kind}", season="winter", hours=24.0, controller=kind, spot=kind == "mpc-sa")
    sc = load_scenario(path)
    quiet = run_inprocess(sc, tmp_path / "quiet.mcap", progress=False)
    with CpuHogs():
        loaded = run_inprocess(sc, tmp_path / "loaded.mcap", progress=False)
    assert _split(quiet, sc.run_id)[0] == _split(loaded, sc.run_id)[0]
