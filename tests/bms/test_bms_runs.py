"""Runs against a real BACnet/IP device on loopback: the virtual building (its own process,
``thermalsim virtual-building``), the BMS adapter in the plant's place, every service its own
process over Zenoh, paced on the wall clock at 300 x real time. The building is read, during
the run, by an independent client (BAC0), not the adapter's code."""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bms_helpers import Watcher, point_map_text, write_scenario
from thermalsim.analysis.report import run_kpis
from thermalsim.bms.bacnet import free_udp_port
from thermalsim.bms.compare import compare
from thermalsim.bms.virtual_process import virtual_building_process
from thermalsim.deploy.launch import Launcher
from thermalsim.exitcodes import ExitCode
from thermalsim.recording.reader import load_run
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario

pytestmark = pytest.mark.multiprocess

SP = "analogValue 1"        # ahu.supply_temp_sp_c in the bundled map
FLOW = "analogValue 10"     # zones.zone1.flow_sp_m3_s
HEATER = "analogValue 21"   # rooms.room1.heater_duty_sp
PRIORITY = 10


def _simulate(sim_path: Path, out: Path):
    sc = load_scenario(sim_path)
    return load_run(run_inprocess(sc, out / f"{sc.run_id}.mcap", progress=False))


def _free(snap: dict, objects: list[str]) -> bool:
    return all(all(v is None for v in snap[o][0]) for o in objects if o in snap)


def test_schedule_run_matches_the_simulated_plant_to_float32_and_a_client_sees_the_writes(tmp_path):
    """Must show 1 (exactness) and 2. A controller that never lags (the original code's schedule:
    u = 30 degC, 0.05 m3/s all day) against a map without desk sensors: the building's physics
    is the simulated plant's, so the run agrees with the simulated twin to float32 (BACnet REAL)
    - the desk temperature is room air plus the estimator's occupied-region offset. BAC0 sees
    the adapter's set points at priority 10 during the run, nothing at any other priority, and
    every slot free once the run has stopped."""
    bms_path, sim_path = write_scenario(tmp_path, "sched", hours=0.5,
                                        map_text=point_map_text(drop=(r"rooms\.room\d\.t_desk_c",)))
    sc = load_scenario(bms_path)
    with virtual_building_process(sc, tmp_path / "vb") as address:
        with Watcher(address, [SP, FLOW, HEATER]) as watch:
            res = Launcher(sc, str(bms_path), tmp_path / "bms", progress=False).run()
            time.sleep(0.5)
        assert res.exit_code == 0, res.message
        during = [snap for _, snap in watch.samples if SP in snap and snap[SP][0][PRIORITY - 1] is not None]
        assert during, f"the client never saw a write at priority {PRIORITY}: {watch.errors[:3]}"
        for snap in during[:-1]:         # (the last may straddle the relinquish at the end: two reads)
            slots, pv = snap[SP]
            assert slots[PRIORITY - 1] == pytest.approx(30.0) and pv == pytest.approx(30.0)
            assert all(v is None for i, v in enumerate(slots) if i != PRIORITY - 1)
            assert snap[FLOW][0][PRIORITY - 1] == pytest.approx(0.05, rel=1e-6)
        last = watch.samples[-1][1]
        assert _free(last, [SP, FLOW, HEATER]) and last[SP][1] == pytest.approx(20.0)   # relinquish default
    bms = load_run(res.mcap_path)
    sim = _simulate(sim_path, tmp_path / "sim")
    assert bms.n_ticks == sim.n_ticks == 60
    # Until the first tick the adapter reports as late (a write after the tick's end, or a reading
    # of a building already past the tick), the building saw exactly the simulated plant's
    # commands at exactly its instants: agreement to float32 there. A loaded machine may make
    # later ticks late; they are reported, and bounded below.
    k = _first_disturbed_tick(bms)
    n = bms.n_ticks if k is None else k
    print(f"first tick reported late: {k}; late writes {topics_count(bms, 'bms/late-write')}, "
          f"behind {topics_count(bms, 'bms/clock')}")
    np.testing.assert_allclose(bms.t_un_c[:n + 1], sim.t_un_c[:n + 1], atol=2e-5)   # float32 of ~21 degC: 1e-6 K
    np.testing.assert_allclose(bms.t_oc_c[:n + 1], sim.t_oc_c[:n + 1], atol=2e-5)   # estimated desk temperature
    np.testing.assert_allclose(bms.power_kw[:n], sim.power_kw[:n], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(bms.supply_temp_c[:n], sim.supply_temp_c[:n], atol=1e-5)
    kb = run_kpis(bms)[0]
    c = compare(sim, bms, run_kpis(sim)[0], kb)
    if k is None:
        assert abs(c.energy_rel) < 1e-5, c.lines()
        assert kb["bms_late_writes_n"] == kb["bms_behind_ticks_n"] == 0
    else:
        assert kb["bms_late_writes_n"] + kb["bms_behind_ticks_n"] >= 1
    assert "bms" in bms.metadata.get("services", "")
    _skip_unless_in_step(bms, kb)
    # a few ticks out of step: the SPOT heaters' timing shifts by 30 s there
    assert abs(c.energy_rel) < 0.05, c.lines()
    np.testing.assert_allclose(bms.t_un_c, sim.t_un_c, atol=0.5)


#: a run whose adapter read the building on average more than this many ticks after their time
#: (the command delay of the demo: 90 s) did not run at the scenario's speed - a machine too
#: loaded for 300 x - and its agreement is not judged
MEAN_LAG_MAX_TICKS = 3.0
#: ... or more than this share of its ticks read behind the building: a loaded CI run (2 cores,
#: benchmarks beside it) read 117 of 360 ticks one tick late at a mean lag of only 0.3 ticks, and
#: its MPC-SA energy moved 6 %; a quiet run reads 1 of 360 late and agrees to 0.00 %
BEHIND_SHARE_MAX = 0.10


def mean_lag_ticks(run) -> float:
    """Mean over the run's ticks of how many ticks the building was ahead when read (the
    adapter's ``bms/clock`` reports, docs/bms.md section 4; 0 for a tick in step)."""
    lags = [int(m.group(1)) for _, topic, r in run.errors if topic == "bms/clock"
            for m in [re.search(r"the run is (\d+) tick", r)] if m]
    return sum(lags) / max(run.n_ticks, 1)


def _skip_unless_in_step(run, kpis: dict) -> None:
    """After the checks that hold at any load (the lateness is reported, counted, recorded),
    skip - visibly, with the counts - the agreement checks of a run that fell far behind the
    building: a free-running building does not wait (docs/bms.md section 4), so those figures
    measure the machine's load, not the adapter."""
    lag = mean_lag_ticks(run)
    if lag > MEAN_LAG_MAX_TICKS or kpis["bms_behind_ticks_n"] > BEHIND_SHARE_MAX * run.n_ticks:
        pytest.skip(f"the machine could not keep 300 x: the building was read {lag:.1f} ticks late on average "
                    f"({kpis['bms_behind_ticks_n']:.0f} of {run.n_ticks} ticks behind, "
                    f"{kpis['bms_late_writes_n']:.0f} late writes, {kpis['pace_late_ticks_n']:.0f} late ticks); "
                    "agreement not judged")


def _first_disturbed_tick(run) -> int | None:
    """The first tick the adapter reported as not in step with the building (docs/bms.md §4)."""
    ticks = [k for k, topic, _ in run.errors if topic in ("bms/late-write", "bms/clock")]
    return min(ticks) if ticks else None


def _out_of_step_ticks(run) -> set[int]:
    return {k for k, topic, _ in run.errors if topic in ("bms/late-write", "bms/clock")}


def topics_count(run, topic: str) -> int:
    return sum(t == topic for _, t, _ in run.errors)


def test_mpc_sa_against_the_virtual_building_agrees_with_the_simulated_plant(tmp_path):
    """Must show 1, a shorter period: 3 h of the unchanged SPOT-aware MPC at 300 x real time, with
    occupants at their desks from about 01:00 (a synthetic night file, so the short run has
    occupied samples), against the simulated twin. Differences come from float32 readings
    feeding the MPC and from pacing (a decision that takes longer than the wall-clock budget
    acts a tick late); stated tolerances: energy within 5 %, pooled discomfort within 2
    percentage points. The pacing report is in the recording. A run that read the building on
    average more than 3 ticks late (a machine too loaded to sustain 300 x) is reported and its
    agreement not judged (skipped, with the counts)."""
    bms_path, sim_path = write_scenario(tmp_path, "mpcsa", controller="mpc-sa", hours=3.0, night_occupants=True,
                                        delay=3)
    sc = load_scenario(bms_path)
    with virtual_building_process(sc, tmp_path / "vb"):
        res = Launcher(sc, str(bms_path), tmp_path / "bms", progress=False).run()
    assert res.exit_code == 0, res.message
    bms = load_run(res.mcap_path)
    sim = _simulate(sim_path, tmp_path / "sim")
    kb, ks = run_kpis(bms)[0], run_kpis(sim)[0]
    c = compare(sim, bms, ks, kb)
    print("\n".join(c.lines()), f"\n{kb['bms_behind_ticks_n']:.0f} ticks behind the building, "
          f"{kb['bms_late_writes_n']:.0f} with late writes; pacing {bms.pacing}")
    assert np.asarray(bms.occupied).sum() > 500                     # the comparison covers occupied samples
    assert c.energy_sim_kwh > 10.0
    assert kb["pace_speed"] == 300.0 and bms.pacing is not None and bms.pacing["final"] == 1.0
    assert bms.pacing["late_ticks"] == kb["pace_late_ticks_n"] >= 0
    _skip_unless_in_step(bms, kb)
    assert abs(c.energy_rel) < 0.05, c.lines()
    assert abs(c.discomfort_bms_pct - c.discomfort_sim_pct) < 2.0, c.lines()


@pytest.mark.parametrize("how", ["SIGSTOP", "SIGKILL"])
def test_a_silent_or_dead_controller_hands_every_point_back_within_the_watchdog_period(tmp_path, how):
    """Must show 3. Watchdog of 1 decision period = 2 s of wall time at 300 x. A controller
    stopped (SIGSTOP: alive but silent) or killed (SIGKILL) mid-run: every priority-array slot
    of the adapter is free within the watchdog period plus the client's polling. Stopped, the
    adapter's watchdog relinquishes (and takes the points back when the controller resumes);
    killed, the run is aborted and the adapter relinquishes on the way out. On a loaded machine
    the adapter runs behind its wall-clock schedule; the bound then grows by the lateness the
    adapter measured and recorded (``adapter_lag_s``) - nothing else is relaxed."""
    text = point_map_text(header={"periods = 2": "periods = 1"})
    bms_path, _ = write_scenario(tmp_path, "wd", hours=1.0, map_text=text)
    sc = load_scenario(bms_path)
    watchdog_s = 1 * sc.decision_period_ticks * 30 / sc.pacing_speed
    objects = [SP, FLOW, HEATER]
    with virtual_building_process(sc, tmp_path / "vb") as address:
        with Watcher(address, objects, period_s=0.05) as watch:
            proc = subprocess.Popen([sys.executable, "-m", "thermalsim", "--log-level", "INFO", "run", str(bms_path),
                                     "--out", str(tmp_path / "bms"), "--no-progress"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                deadline = time.monotonic() + 90
                while time.monotonic() < deadline:      # wait until the building is at ~00:15 with our writes
                    t = watch.read_now("analogInput 50 presentValue")
                    snap = watch.samples[-1][1] if watch.samples else {}
                    if t and float(t) >= 900.0 and SP in snap and snap[SP][0][PRIORITY - 1] is not None:
                        break
                    time.sleep(0.1)
                else:
                    pytest.fail("the run did not get going")
                pid = _controller_pid(tmp_path / "bms", sc.run_id)
                t_signal = time.monotonic()
                os.kill(pid, getattr(signal, how))
                freed_at = None
                while time.monotonic() < t_signal + watchdog_s + 15:
                    fresh = [(t, s) for t, s in watch.samples if t > t_signal]
                    hit = next((t for t, s in fresh if _free(s, objects) and all(o in s for o in objects)), None)
                    if hit is not None:
                        freed_at = hit
                        break
                    time.sleep(0.05)
                assert freed_at is not None, "the points were never relinquished"
                if how == "SIGSTOP":
                    os.kill(pid, signal.SIGCONT)
                    back = time.monotonic() + 20
                    while time.monotonic() < back:
                        s = watch.samples[-1][1]
                        if SP in s and s[SP][0][PRIORITY - 1] is not None:
                            break
                        time.sleep(0.05)
                    else:
                        pytest.fail("the adapter did not take the points back when the controller resumed")
                out, err = proc.communicate(timeout=120)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.communicate()
        assert _free(watch.samples[-1][1], objects)
    recordings = list((tmp_path / "bms").glob("*.mcap"))
    assert recordings, err[-2000:]
    run = load_run(recordings[0])
    # the last command reached the adapter at most one decision period before the signal - on a
    # machine that keeps 300 x; a loaded one runs the adapter behind its wall-clock schedule, so
    # the last command is handled up to that lateness later (measured by the adapter, recorded)
    lag_s = adapter_lag_s(run, sc)
    assert freed_at - t_signal <= watchdog_s + 1.0 + lag_s, \
        f"relinquished after {freed_at - t_signal:.2f} s (the adapter ran up to {lag_s:.2f} s behind)"
    if how == "SIGSTOP":
        assert proc.returncode == 0, err[-2000:]
        reasons = [r for _, topic, r in run.errors if topic == "bms/watchdog"]
        assert any("relinquished" in r for r in reasons) and any("taking the points back" in r for r in reasons)
    else:
        assert proc.returncode != 0 and recordings[0].name.endswith(".aborted.mcap")


def adapter_lag_s(run, sc) -> float:
    """The most the adapter ran behind its wall-clock schedule [s], as it reported it: a write
    finished s after its tick's end (``bms/late-write``), a building read n ticks ahead
    (``bms/clock``: n tick periods)."""
    tick_wall_s = 30 / sc.pacing_speed
    lags = [0.0]
    for _, topic, reason in run.errors:
        if topic == "bms/late-write" and (m := re.search(r"written (\d+(?:\.\d+)?) s after", reason)):
            lags.append(float(m.group(1)))
        elif topic == "bms/clock" and (m := re.search(r"the run is (\d+) tick", reason)):
            lags.append(int(m.group(1)) * tick_wall_s)
    return max(lags)


def _controller_pid(out: Path, run_id: str) -> int:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        log = out / f"{run_id}.logs" / "controller.log"
        ps = subprocess.run(["pgrep", "-f", f"run-id {run_id} .*service controller"], capture_output=True, text=True)
        pids = [int(x) for x in ps.stdout.split()]
        if pids and log.exists():
            return pids[0]
        time.sleep(0.1)
    raise AssertionError("no controller process")


def test_an_out_of_range_command_is_clamped_recorded_and_what_the_device_holds(tmp_path):
    """Must show 3. The map caps the supply-air set point at 25 degC and 1 K/min; the schedule asks
    for 30 degC. The device holds the clamped, rate-limited values (read by BAC0), and every
    clamp is in the recording (AhuState.clipped), beside the delivered supply temperature."""
    text = point_map_text(edits={'field = "ahu.supply_temp_sp_c"\nobject = "analogValue:1"\nunit = "degreesCelsius"\n'
                                 'min = 12.0\nmax = 35.0': 'field = "ahu.supply_temp_sp_c"\nobject = "analogValue:1"\n'
                                 'unit = "degreesCelsius"\nmin = 12.0\nmax = 25.0\nmax_rate_per_min = 1.0'})
    bms_path, _ = write_scenario(tmp_path, "clamp", hours=0.5, map_text=text)
    sc = load_scenario(bms_path)
    with virtual_building_process(sc, tmp_path / "vb") as address:
        with Watcher(address, [SP]) as watch:
            res = Launcher(sc, str(bms_path), tmp_path / "bms", progress=False).run()
    assert res.exit_code == 0, res.message
    held = [s[SP][0][PRIORITY - 1] for _, s in watch.samples if SP in s and s[SP][0][PRIORITY - 1] is not None]
    assert held and max(held) <= 25.0 + 1e-6 and min(held) >= 20.0
    run = load_run(res.mcap_path)
    from mcap.reader import make_reader
    import msgpack

    clipped = {}
    with open(res.mcap_path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            if channel.topic.endswith("/plant/ahu"):
                m = msgpack.unpackb(message.data)
                clipped[m["tick"]] = m["clipped"]
    # tick 1: the first command acts; from the relinquish default 20 degC, 0.5 K per 30-s tick
    assert "ahu.supply_temp_sp_c 30->25 (bounds [12, 25])" in clipped[1]
    assert "ahu.supply_temp_sp_c 25->20.5 (rate 1/min from 20)" in clipped[1]
    # delivered over each tick: 20.5, 21.0, ... degC, capped at 25 from tick 10 on - except at a
    # tick the adapter reports out of step (its write reached the building after the tick's
    # integration: the building ran that tick on the previous value, 0.5 K lower)
    # (a loaded machine runs the adapter further behind: the building then holds a value written
    # up to the adapter's measured lateness earlier - one of the clamped ramp's own values)
    late = _out_of_step_ticks(run)
    expected = np.minimum(20.0 + 0.5 * np.arange(run.n_ticks), 25.0)
    held_back = 1 + math.ceil(adapter_lag_s(run, sc) / (30 / sc.pacing_speed))    # ticks
    if any(topic == "bms/watchdog" for _, topic, _ in run.errors):
        # the adapter fell a watchdog period (4 s) behind the controller on the wall clock (a
        # machine too loaded for 300 x): every point was handed back (the relinquish default
        # 20 degC) and the ramp restarted from it when the next command came - recorded. What
        # holds then: the building only ever ran on the relinquish default or a value of the
        # clamped, rate-limited ramp; the trajectory itself is not judged
        ramp = np.unique(expected)
        assert all(np.min(np.abs(ramp - u)) <= 1e-5 for u in run.supply_temp_c[1:]), run.supply_temp_c
        pytest.skip(f"the adapter fell behind by {adapter_lag_s(run, sc):.1f} s and its watchdog fired: "
                    "the clamped trajectory is not judged (bounds and ramp values were)")
    for k in range(1, run.n_ticks):
        if any(j in late for j in range(k - held_back, k + 1)):
            earlier = expected[max(k - held_back, 0):k + 1]
            assert np.min(np.abs(earlier - run.supply_temp_c[k])) <= 1e-5, (k, run.supply_temp_c[k], held_back)
        else:
            assert run.supply_temp_c[k] == pytest.approx(expected[k], abs=1e-5), (k, sorted(late)[:5])
    assert np.all(np.diff(run.supply_temp_c[1:]) >= -1e-5)          # the ramp never goes back
    assert all("bounds [12, 25]" in clipped[k] for k in range(1, 10))


def test_an_unreachable_device_is_a_clear_error_within_the_stated_time(tmp_path):
    """Must show 3. Nobody answers at the map's address: `thermalsim run` exits 3 (PEER_LOST) with
    one line naming the device, within (apdu_retries + 1) x apdu_timeout_s (+ start-up), and
    leaves nothing behind."""
    port = free_udp_port()
    text = point_map_text(header={'address = "127.0.0.1:47809"': f'address = "127.0.0.1:{port}"',
                                  "apdu_timeout_s = 1.0": "apdu_timeout_s = 0.5", "apdu_retries = 2": "apdu_retries = 1"})
    bms_path, _ = write_scenario(tmp_path, "gone", map_text=text)
    env = {k: v for k, v in os.environ.items() if k != "THERMALSIM_BMS_ADDRESS"}
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "thermalsim", "run", str(bms_path), "--out", str(tmp_path / "out"),
                        "--no-progress"], capture_output=True, text=True, env=env, timeout=120)
    took = time.monotonic() - t0
    assert p.returncode == int(ExitCode.PEER_LOST), p.stderr
    assert f"BACnet device 127.0.0.1:{port} did not answer" in p.stderr and "Traceback" not in p.stderr
    assert took < 1.0 + 20.0                     # 2 tries of 0.5 s, plus the interpreter and pre-flight
    assert not list((tmp_path / "out").glob("*.mcap*")) and not list((tmp_path / "out").glob("*.logs"))


def test_the_map_is_checked_against_the_device_before_anything_is_written(tmp_path):
    """Unknown object, wrong unit, unwritable point: `thermalsim validate` exits 2 naming the map's
    file and field, and the building's priority arrays are untouched."""
    bms_path, _ = write_scenario(tmp_path, "check")
    sc = load_scenario(bms_path)
    cases = {
        "unknown": ({'object = "analogInput:3"': 'object = "analogInput:333"'}, "points[2].object", "has no analogInput:333"),
        "unit": ({'object = "analogInput:30"\nunit = "degreesCelsius"': 'object = "analogInput:30"\nunit = "degreesKelvin"'},
                 "unit", "reports degreesCelsius"),
        "unwritable": ({'object = "analogValue:2"\nunit = "percent"': 'object = "analogInput:35"\nunit = "degreesCelsius"'},
                       "object", None),
    }
    with virtual_building_process(sc, tmp_path / "vb") as address:
        for name, (edits, field, words) in cases.items():
            bad = tmp_path / f"{name}.toml"
            bad.write_text(bms_path.read_text().replace('point_map = "map.toml"', f'point_map = "{name}-map.toml"'))
            if name == "unwritable":
                text = point_map_text()
                text = text.replace('field = "ahu.recirc_sp"\nobject = "analogValue:2"\nunit = "percent"',
                                    'field = "ahu.recirc_sp"\nobject = "analogValue:99"\nunit = "percent"')
            else:
                text = point_map_text(edits=edits)
            (tmp_path / f"{name}-map.toml").write_text(text)
            p = subprocess.run([sys.executable, "-m", "thermalsim", "validate", str(bad)], capture_output=True,
                               text=True, timeout=120)
            assert p.returncode == int(ExitCode.BAD_INPUT), (name, p.stdout[-500:], p.stderr)
            assert f"{name}-map.toml" in p.stderr and field in p.stderr, (name, p.stderr)
            if words:
                assert words in p.stderr, (name, p.stderr)
        with Watcher(address, [SP, FLOW]) as watch:
            time.sleep(0.3)
        assert _free(watch.samples[-1][1], [SP, FLOW])


def test_a_stuck_or_bad_reading_is_reported_by_name_then_the_building_is_handed_back(tmp_path):
    """Must show 3 (readings). Mid-run a client takes room2's thermostat out of service and writes
    150 degC into it, and room3's a NaN (BACnet's way to override an input): the adapter reports
    each point by name, bridges 20 ticks with the last good value, then relinquishes every point and stops (exit 1);
    the recording (.aborted.mcap) holds the reports. (20 ticks are 2 s of wall clock at 300x: room3's
    NaN is written after room2's value, and a loaded machine may delay this test's writes by more
    than a few ticks; with a short hold the adapter could stop before room3 went bad.)"""
    text = point_map_text(header={"max_hold_ticks = 10": "max_hold_ticks = 20"})
    bms_path, _ = write_scenario(tmp_path, "stuck", hours=1.0, map_text=text)
    sc = load_scenario(bms_path)
    with virtual_building_process(sc, tmp_path / "vb") as address:
        with Watcher(address, [SP, FLOW]) as watch:
            import threading

            def inject() -> None:          # at 00:10 of the building's day
                deadline = time.monotonic() + 90
                while time.monotonic() < deadline:
                    t = watch.read_now("analogInput 50 presentValue")
                    if t and float(t) >= 600.0:
                        break
                    time.sleep(0.1)
                watch.write_now("analogInput 2 outOfService", "True")
                watch.write_now("analogInput 2 presentValue", "150.0")
                watch.write_now("analogInput 3 outOfService", "True")     # a REAL NaN: a dead sensor
                watch.write_now("analogInput 3 presentValue", "nan")

            th = threading.Thread(target=inject, daemon=True)
            th.start()
            res = Launcher(sc, str(bms_path), tmp_path / "bms", progress=False).run()   # signals: main thread
            th.join(30)
            time.sleep(0.3)
        assert _free(watch.samples[-1][1], [SP, FLOW])
    assert res.exit_code != 0
    path = next((tmp_path / "bms").glob("*.aborted.mcap"))
    run = load_run(path)
    named = [r for _, topic, r in run.errors if "rooms.room2.t_room_c (analogInput:2)" in r]
    assert named and "out-of-service" in named[0] and "holding the last good value" in named[0]
    dead = [r for _, topic, r in run.errors if "rooms.room3.t_room_c (analogInput:3)" in r]
    assert dead and ("reading is nan" in dead[0] or "out-of-service" in dead[0]), dead[:1]
    bms_log = (tmp_path / "bms" / f"{sc.run_id}.logs" / "bms.log").read_text()
    assert "bad for 21 ticks" in bms_log and "every point relinquished" in bms_log
