"""The multi-process path: real OS processes, real Zenoh sessions on loopback, real MCAP."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest

from thermalsim.deploy.launch import Launcher
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.bus import free_tcp_port
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario

pytestmark = pytest.mark.multiprocess


def _data(messages):
    """(topic, log_time, bytes) of the data messages (no error reports, no done counts - which
    legitimately include the error reports)."""
    return [(m.topic, m.log_time_ns, m.data) for m in messages
            if not m.topic.endswith("/error") and not m.topic.endswith("/done")]


def test_in_process_and_multi_process_give_identical_recordings(make_scenario, tmp_path):
    path = make_scenario("same", season="summer", hours=3.0, controller="reactive", spot=True)
    sc = load_scenario(path)
    a = run_inprocess(sc, tmp_path / "inproc" / "run.mcap", progress=False)
    res = Launcher(sc, str(path), tmp_path / "multi", progress=False).run()
    assert res.exit_code == 0, res.message
    assert len(res.processes) == 11 and len(set(res.pids.values())) == 11   # 11 distinct OS processes
    b = res.mcap_path
    ma, meta_a, fin_a = read_recording(a)
    mb, meta_b, fin_b = read_recording(b)
    assert fin_a and fin_b
    assert len(ma) == len(mb) > 0
    assert [(m.topic, m.log_time_ns, m.sequence, m.data) for m in ma] == \
           [(m.topic, m.log_time_ns, m.sequence, m.data) for m in mb]
    assert meta_a == meta_b
    assert a.read_bytes() == b.read_bytes()                                   # byte-identical files
    ra, rb = load_run(a), load_run(b)
    assert ra.complete and rb.complete and ra.n_ticks == 360
    assert (ra.power_kw == rb.power_kw).all() and (ra.t_oc_c == rb.t_oc_c).all()


def _run_cli(scenario: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "thermalsim", "--log-level", "INFO", "run", str(scenario),
                             "--out", str(out), "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _pids_of(log_dir: Path, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (log_dir / "plant.log").exists() and "ready" in (log_dir / "plant.log").read_text():
            return
        time.sleep(0.1)
    raise AssertionError("services did not start")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purpose
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


def _parent_pid(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        return int(fh.read().rsplit(")", 1)[1].split()[1])   # field 4, after the command in parentheses


def _descends_from(pid: int, root: int) -> bool:
    """Whether ``pid`` is ``root`` or one of its descendants (so a test only ever signals the
    processes of its own run, never another test's run with the same name on this machine)."""
    while pid > 1:
        if pid == root:
            return True
        try:
            pid = _parent_pid(pid)
        except (OSError, ValueError, IndexError):
            return False
    return False


def _service_pids(run_name_prefix: str, root: int) -> dict[str, int]:
    out = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or not _descends_from(int(pid), root):
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        args = [c.decode(errors="replace") for c in cmd]
        if "--run-id" in args and args[args.index("--run-id") + 1].startswith(run_name_prefix):
            mod = args[args.index("-m") + 1] if "-m" in args else "?"
            name = args[args.index("--service") + 1] if "--service" in args else mod.rsplit(".", 1)[1]
            out[name] = int(pid)
    return out


@pytest.mark.parametrize("victim", ["plant", "spot-room3", "logger"])
def test_kill_9_is_reported_within_2_s_and_everything_stops(make_scenario, tmp_path, victim):
    name = f"kill-{victim}"
    path = make_scenario(name, hours=24.0, controller="schedule")
    sc = load_scenario(path)
    out = tmp_path / "out"
    proc = _run_cli(path, out)
    log_dir = out / f"{sc.run_id}.logs"
    _pids_of(log_dir)
    time.sleep(1.5)                                    # let it run a few hundred ticks
    pids = _service_pids(name, proc.pid)
    assert victim in pids and "coordinator" in pids and len(pids) == 11, pids
    t_kill = time.time()
    os.kill(pids[victim], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode != 0
    m = re.search(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) coordinator ERROR run aborted at tick (\d+): "
                  r"service '([\w-]+)' died", stderr)
    assert m, stderr[-3000:]
    assert m.group(3) == victim
    t_report = time.mktime(time.strptime(m.group(1)[:19], "%Y-%m-%d %H:%M:%S")) + int(m.group(1)[20:]) / 1000
    assert t_report - t_kill < 2.0, f"reported after {t_report - t_kill:.2f} s"
    time.sleep(0.5)
    assert not any(_alive(p) for p in pids.values()), {n: p for n, p in pids.items() if _alive(p)}
    # the recording so far is readable
    if victim == "logger":
        partial = out / f"{sc.run_id}.mcap.partial"
        assert partial.exists() and not (out / f"{sc.run_id}.mcap").exists()
        run = load_run(partial)
    else:
        aborted = out / f"{sc.run_id}.aborted.mcap"
        assert aborted.exists() and not (out / f"{sc.run_id}.mcap").exists()
        run = load_run(aborted)
    assert not run.complete and 0 < run.n_ticks < sc.n_ticks


def test_malformed_messages_are_rejected_and_the_run_continues(make_scenario, tmp_path):
    """Malformed messages on the owners' own keys (sent with credentials stolen from the run's
    secrets folder: the router lets only the owner put there) are refused by every receiver,
    reported, and change nothing; a put on a key nobody owns never arrives."""
    from rogue import open_rogue, stolen_credential

    # 12 h (1,440 ticks): long enough that the run is still going when the rogues, opened under
    # load, put their messages (with 2 h a loaded run ended first and the controller never saw them)
    path = make_scenario("garbage", hours=12.0, controller="reactive")
    sc = load_scenario(path)
    clean = run_inprocess(sc, tmp_path / "clean" / "run.mcap", progress=False)
    port = free_tcp_port()
    root = f"thermalsim/{sc.run_id}"
    injected = threading.Event()

    def inject() -> None:
        deadline = time.monotonic() + 60
        partial = tmp_path / "multi" / f"{sc.run_id}.mcap.partial"
        while not partial.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        out = tmp_path / "multi"
        rogues = {n: open_rogue(f"tcp/127.0.0.1:{port}", root, stolen_credential(out, sc.run_id, n))
                  for n in ("plant", "controller", "spot-room1")}
        try:
            time.sleep(0.3)
            rogues["plant"].put("plant/rooms", b"\xc1 not msgpack")
            rogues["controller"].put("control/ahu", msgpack.packb({"schema": "thermalsim.AhuCommand",
                                                                   "schema_version": 1}))
            bad_spot = {"schema": "thermalsim.SpotCommand", "schema_version": 1, "run_id": sc.run_id, "tick": 5,
                        "sim_time_s": 150, "source": "spot-room1", "room_id": "room1", "fan_speed_m_s": float("nan"),
                        "heater_duty": 0.0, "mode": "off"}
            rogues["spot-room1"].put("spot/room1/command", msgpack.packb(bad_spot))
            rogues["plant"].put("plant/nonsense", b"\x80")        # nobody owns it: the router drops it
            time.sleep(0.3)
        finally:
            for r in rogues.values():
                r.close()
        injected.set()

    t = threading.Thread(target=inject, daemon=True)
    t.start()
    res = Launcher(sc, str(path), tmp_path / "multi", progress=False, port=port).run()
    t.join(10)
    assert injected.is_set()
    assert res.exit_code == 0, res.message
    run = load_run(res.mcap_path)
    assert run.complete
    reasons = " | ".join(r for _, _, r in run.errors)
    assert "not valid msgpack" in reasons
    assert "required field is missing" in reasons
    assert "must be finite" in reasons
    assert "plant/nonsense" not in reasons and "unknown-topic" not in reasons
    sources = {m.topic.split("/")[3] for m in read_recording(res.mcap_path)[0] if m.topic.endswith("/error")}
    assert {"logger", "plant", "controller"} <= sources
    # every data message is exactly what the clean run produced: nothing was corrupted
    assert _data(read_recording(res.mcap_path)[0]) == _data(read_recording(clean)[0])


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_sigint_stops_everything_and_finishes_the_recording(make_scenario, tmp_path, sig):
    name = f"stop-{sig.name.lower()}"
    path = make_scenario(name, hours=24.0)
    sc = load_scenario(path)
    out = tmp_path / "out"
    proc = _run_cli(path, out)
    _pids_of(out / f"{sc.run_id}.logs")
    time.sleep(1.0)
    pids = _service_pids(name, proc.pid)
    assert len(pids) == 11
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    assert proc.returncode != 0
    time.sleep(0.3)
    assert not any(_alive(p) for p in pids.values())
    finished = out / f"{sc.run_id}.interrupted.mcap"
    assert finished.exists() and not (out / f"{sc.run_id}.mcap").exists()
    messages, meta, was_finished = read_recording(finished)
    assert was_finished and meta["run_status"]["status"] == "interrupted"
    run = load_run(finished)
    assert 0 < run.n_ticks < sc.n_ticks and not run.complete
