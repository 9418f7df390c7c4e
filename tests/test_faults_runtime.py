"""Faults of a real multi-process run (issue 10): a wedged service, a stopped one, the
coordinator killed, and TLS through the real launcher. Every run here is real OS processes
over the run's authenticated Zenoh router on loopback.

* wedge: a test-only plant core (tests/faultcores/wedging.py) whose step never returns at a
  chosen tick while its Zenoh session lives. The coordinator must name it within 5 s of its
  progress deadline, blame nobody else, end the run cleanly (every other service exits, the
  recording is finished readable as ``.aborted.mcap``) and the launcher exits FAULT.
* SIGSTOP of a service: the stopped one is blamed, not the peers waiting for it.
* kill -9 of the coordinator: the launcher says so in one clear line, exits FAULT (never a
  signal-derived code), every service exits, the recording is labelled.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from thermalsim.exitcodes import ExitCode
from thermalsim.recording.reader import load_run
from thermalsim.scenario import Scenario, load_scenario

pytestmark = pytest.mark.multiprocess
HERE = Path(__file__).resolve().parent
GRACE_S = 3.0           # the scenario's bus.progress_grace_s (the schedule controller declares no long step)


def _scenario(make_scenario, name: str, *, hours: float, table: Path | None = None, extra: str = "") -> Path:
    path = make_scenario(name, hours=hours, controller="schedule")
    text = path.read_text() + f"\n[bus]\nprogress_grace_s = {GRACE_S}\n{extra}"
    if table is not None:
        text += f'\n[services]\ntable = "{table}"\n'
    path.write_text(text)
    return path


def _wedging_table(folder: Path, at_tick: int) -> Path:
    """The default services table with the plant's core replaced by the wedging one."""
    default = (HERE.parent / "deploy" / "services" / "default.toml").read_text()
    old = 'core = "thermalsim.services.plant.core:PlantCore"'
    assert old in default
    table = folder / "wedging.toml"
    table.write_text(default.replace(old, f'core = "faultcores.wedging:WedgingPlant"\n'
                                          f'module = "thermalsim.services.plant"\n'
                                          f'options = {{ wedge_at_tick = {at_tick} }}'))
    return table


def _run_cli(scenario: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), env.get("PYTHONPATH", "")) if p)
    return subprocess.Popen([sys.executable, "-m", "thermalsim", "--log-level", "INFO", "run", str(scenario),
                             "--out", str(out), "--no-progress", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _stamp(line_time: str) -> float:
    """Wall-clock seconds of a log line's 'YYYY-mm-dd HH:MM:SS,mmm' (local time)."""
    return time.mktime(time.strptime(line_time[:19], "%Y-%m-%d %H:%M:%S")) + int(line_time[20:23]) / 1000


def _pids(run_id: str) -> dict[str, int]:
    """The run's processes (coordinator and services) by name, from /proc."""
    out = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            args = [a.decode(errors="replace") for a in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")]
        except OSError:
            continue
        if "--run-id" in args and args[args.index("--run-id") + 1] == run_id and "-m" in args:
            mod = args[args.index("-m") + 1]
            out[args[args.index("--service") + 1] if "--service" in args else mod.rsplit(".", 1)[1]] = int(pid)
    return out


def _wait_ready(log_dir: Path, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        logs = list(log_dir.glob("*.log"))
        if len(logs) >= 10 and all("ready" in p.read_text(errors="replace") for p in logs):
            return
        time.sleep(0.05)
    raise AssertionError("services did not become ready")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _assert_labelled_aborted(out: Path, run_id: str, n_ticks: int) -> None:
    assert not (out / f"{run_id}.mcap").exists(), "an aborted run left a complete-looking recording"
    aborted = out / f"{run_id}.aborted.mcap"
    assert aborted.exists(), sorted(p.name for p in out.iterdir())
    run = load_run(aborted)
    assert not run.complete and 0 < run.n_ticks < n_ticks


def test_a_wedged_service_is_named_within_5_s_of_its_deadline(make_scenario, tmp_path: Path) -> None:
    at_tick = 60
    path = _scenario(make_scenario, "wedge", hours=6.0, table=_wedging_table(tmp_path, at_tick))
    sc = load_scenario(path)
    out = tmp_path / "out"
    proc = _run_cli(path, out)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == int(ExitCode.FAULT), stderr[-3000:]
    plant_log = (out / f"{sc.run_id}.logs" / "plant.log").read_text()
    wedged = re.search(r"WEDGED at tick (\d+) at ([\d.]+)", plant_log)
    assert wedged and int(wedged.group(1)) == at_tick, plant_log[-2000:]
    m = re.search(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) coordinator ERROR run aborted at tick \d+: "
                  r"progress deadline passed \(([^)]*)\)", stderr)
    assert m, stderr[-3000:]
    assert m.group(2) == f"plant {GRACE_S:.0f} s", m.group(2)     # the wedged one, and only it
    late = _stamp(m.group(1)) - float(wedged.group(2)) - GRACE_S
    assert -0.5 < late < 5.0, f"named {late:.2f} s after its deadline"
    assert "run failed: run aborted: progress deadline passed" in stderr
    for peer in ("controller", "weather", "logger", "spot-room1"):
        assert f"progress deadline passed ({peer}" not in stderr
    _assert_labelled_aborted(out, sc.run_id, sc.n_ticks)
    assert not [p for p in _pids(sc.run_id).values() if _alive(p)], "a process of the run outlived it"
    assert not (out / f"{sc.run_id}.secrets").exists()


def _signal_one_process(make_scenario, tmp_path: Path, name: str, victim: str, sig: signal.Signals,
                        timeout_s: float) -> tuple[Scenario, Path, int, str, dict[str, int]]:
    """Start a day through the real CLI, send ``sig`` to the process ``victim`` once every service is
    ready, and wait for the CLI: (scenario, output folder, exit code, stderr, the run's pids)."""
    path = _scenario(make_scenario, name, hours=24.0)
    sc = load_scenario(path)
    out = tmp_path / "out"
    proc = _run_cli(path, out)
    try:
        _wait_ready(out / f"{sc.run_id}.logs")
        time.sleep(1.0)
        pids = _pids(sc.run_id)
        assert victim in pids and len(pids) == 11, pids
        os.kill(pids[victim], sig)
        _, stderr = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return sc, out, proc.returncode, stderr, pids


def test_sigstop_of_a_service_blames_the_stopped_one(make_scenario, tmp_path: Path) -> None:
    sc, out, returncode, stderr, pids = _signal_one_process(make_scenario, tmp_path, "stop", "controller",
                                                            signal.SIGSTOP, 120)
    assert returncode == int(ExitCode.FAULT), stderr[-3000:]
    verdict = re.search(r"run failed: (.*)", stderr)
    assert verdict, stderr[-3000:]
    line = verdict.group(1)
    print(f"the verdict: {line}")
    assert "controller" in line and "stopped (SIGSTOP)" in line, line
    for peer in ("plant", "weather", "logger", "occupancy", "spot-room"):
        assert f"service '{peer}" not in line and f"({peer} " not in line, line
    _assert_labelled_aborted(out, sc.run_id, sc.n_ticks)
    time.sleep(0.5)
    assert not [p for p in pids.values() if _alive(p)], "a process of the run outlived it"


def test_kill_9_of_the_coordinator_gives_a_clear_message_and_a_table_code(make_scenario, tmp_path: Path) -> None:
    sc, out, returncode, stderr, pids = _signal_one_process(make_scenario, tmp_path, "killcoord", "coordinator",
                                                            signal.SIGKILL, 90)
    assert returncode == int(ExitCode.FAULT), (returncode, stderr[-3000:])
    assert "Traceback" not in stderr
    assert re.search(r"run failed: the coordinator \(pid \d+\) was killed by SIGKILL", stderr), stderr[-3000:]
    time.sleep(0.5)
    assert not [n for n, p in pids.items() if _alive(p)], "a service outlived the coordinator"
    _assert_labelled_aborted(out, sc.run_id, sc.n_ticks)
    assert not (out / f"{sc.run_id}.secrets").exists()


def test_tls_through_the_real_launcher_gives_the_same_recording(make_scenario, tmp_path: Path) -> None:
    """``[bus] tls = true``: a run CA and router certificate are made for the run, the router
    listens on tls/127.0.0.1 and every service verifies it with the CA; the recording is the
    in-process run's, byte for byte in its data."""
    from thermalsim.recording.reader import read_recording
    from thermalsim.runtime.inprocess import run_inprocess

    path = _scenario(make_scenario, "tls", hours=1.0, extra="tls = true\n")
    sc = load_scenario(path)
    assert sc.bus.tls
    out = tmp_path / "tls"
    proc = _run_cli(path, out)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr[-3000:]
    assert "on tls/127.0.0.1:" in stderr and "(TLS)" in stderr, stderr[-2000:]
    assert not (out / f"{sc.run_id}.secrets").exists(), "the run's keys and passwords outlived it"
    reference = run_inprocess(sc, tmp_path / "inproc" / "run.mcap", progress=False)

    def data(p: Path) -> list[tuple[str, int, bytes]]:
        return [(m.topic, m.log_time_ns, m.data) for m in read_recording(p)[0]]
    assert data(out / f"{sc.run_id}.mcap") == data(reference)
