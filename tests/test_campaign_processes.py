"""Campaigns over real processes: kill -9 of a sweep leaves no process behind and the rerun
redoes only what is missing or corrupt; a real Dask scheduler with two workers on loopback
gives the same result table as the local run."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from thermalsim.campaign.plan import load_campaign
from thermalsim.campaign.runner import RUNS_DIR, run_campaign

pytestmark = pytest.mark.multiprocess

BASE = ('[run]\nname = "b"\nstart_date = 2016-01-15\nduration_h = {hours}\nseed = 3\nseason = "winter"\n'
        '[weather]\nsource = "kitchener-waterloo-2016-01"\n[occupancy]\nsource = "bundled"\nactuals = "eligible"\n'
        '[controller]\nkind = "schedule"\n')
KPI_COLS = ["key", "shared_from", "run_id", "ener_tot_kwh", "disc_pct_pooled", "disc_pct_pooled_tol001",
            "tdis_kh", "disc_pct_iso_pooled", "lim_viol_kh"]


def _campaign(tmp_path: Path, dates: int, hours: float, extra: str = "") -> Path:
    (tmp_path / "base.toml").write_text(BASE.format(hours=hours))
    ds = ", ".join(f"2016-01-{4 + i:02d}" for i in range(dates))
    camp = tmp_path / "c.toml"
    camp.write_text(f'[campaign]\nname = "procs"\nbase = "base.toml"\ndates = [{ds}]\nweekdays_only = false\n'
                    f'strategies = ["schedule", "reactive"]\nerror_pct = [0, 20]\npatterns = 2\nkeep_mcap = "none"\n'
                    + extra)
    return camp


def _gone(pids: list[int], timeout_s: float) -> list[int]:
    deadline = time.monotonic() + timeout_s
    alive = pids
    while time.monotonic() < deadline:
        alive = [p for p in pids if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        if not alive:
            return []
        time.sleep(0.2)
    return alive


def test_kill_9_of_a_sweep_leaves_no_process_and_rerun_redoes_only_the_missing(tmp_path):
    camp = _campaign(tmp_path, dates=6, hours=10.0)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "thermalsim", "sweep", str(camp), "--out", str(out),
                             "--workers", "2", "--no-progress", "--no-report"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / RUNS_DIR
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if runs.exists() and len([p for p in runs.iterdir() if not p.name.startswith(".")]) >= 2:
            break
        time.sleep(0.1)
    assert proc.poll() is None, "the sweep ended before it could be killed midway"
    family = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    assert len(family) >= 2                                   # the local Dask workers (and their helpers)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert _gone(family, timeout_s=10.0) == []               # workers end with the sweep
    done = sorted(p.name for p in runs.iterdir() if not p.name.startswith("."))
    c = load_campaign(camp)
    n_sim = len(c.simulated_runs)
    assert 2 <= len(done) < n_sim
    # corrupt one finished run: the rerun must name it and redo it, and nothing else that was done
    victim = runs / done[0] / "kpis.json"
    victim.write_text(victim.read_text()[: len(victim.read_text()) // 2])
    kept = {name: (runs / name / "kpis.json").stat().st_mtime_ns for name in done[1:]}
    res = run_campaign(c, out, workers=1, progress=False)
    assert res.redone == [done[0]]
    assert res.n_done_before == len(done) - 1 and res.n_simulated == n_sim - len(done) + 1
    assert {n: (runs / n / "kpis.json").stat().st_mtime_ns for n in kept} == kept
    assert len(res.table) == len(c.runs) and not res.failures
    assert not [p for p in runs.iterdir() if p.name.startswith(".")]
    # the killed sweep never wrote costs.json; the runs it finished kept their cost in their folder
    sim = res.table[res.table["shared_from"] == ""].set_index("key")
    for name in done[1:]:
        assert sim.loc[name, "cpu_total_s"] > 0 and sim.loc[name, "disk_bytes"] > 0, name
    assert sim["cpu_total_s"].notna().all()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_real_dask_scheduler_and_two_workers_give_the_local_table(tmp_path):
    camp = _campaign(tmp_path, dates=2, hours=6.0, extra="workers = 1\n")
    c = load_campaign(camp)
    local = run_campaign(c, tmp_path / "local", workers=1, progress=False)
    dask_bin = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [subprocess.Popen([dask_bin, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                              cwd=tmp_path)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen([dask_bin, "worker", address, "--nthreads", "1", "--no-dashboard",
                                           "--name", f"w{i}", "--local-directory", str(tmp_path / f"w{i}")],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                                          cwd=tmp_path))
        from distributed import Client
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        remote = run_campaign(c, tmp_path / "remote", progress=False, scheduler=address)
    finally:
        for p in procs[::-1]:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    assert not remote.failures and len(remote.table) == len(local.table) == len(c.runs)
    a = local.table[KPI_COLS].reset_index(drop=True)
    b = remote.table[KPI_COLS].reset_index(drop=True)
    assert a.equals(b)
    costs = json.loads((tmp_path / "remote" / "costs.json").read_text())
    assert len({v["worker_pid"] for v in costs.values()}) == 2          # both workers ran runs
    assert all(v["worker_pid"] != os.getpid() for v in costs.values())
    # the outputs came back to the client: the workers wrote nowhere in the campaign folder
    for name in (r.key for r in c.simulated_runs):
        assert json.loads((tmp_path / "remote" / RUNS_DIR / name / "kpis.json").read_text())["complete"] is True
