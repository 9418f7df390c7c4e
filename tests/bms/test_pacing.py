"""Wall-clock pacing, hand-computed: due times, grants, late ticks (services/coordinator/pacing.py)."""
from __future__ import annotations

import pytest

from thermalsim.services.coordinator.pacing import LEAD_TICKS, WallClockPacer


def test_due_times_and_grants_at_300x():
    p = WallClockPacer(speed=300.0)
    assert p.period_s == pytest.approx(0.1)
    assert LEAD_TICKS == 1
    assert p.grantable(5.0) == 2                      # tick 0 (and the lead) before tick 0 completes
    p.start(10.0)                                     # tick 0 complete at t = 10 s
    assert p.due_s(1) == pytest.approx(10.0) and p.due_s(11) == pytest.approx(11.0)
    # due: ticks 0, 1 at t = 10 s; granted one more (the lead)
    assert p.grantable(10.0) == 3 and p.grantable(10.05) == 3 and p.grantable(10.1) == 4
    assert p.until_next_s(10.05) == pytest.approx(0.05)


def test_late_ticks_are_counted_with_one_tick_of_slack():
    p = WallClockPacer(speed=30.0)                    # a tick per wall second
    p.start(0.0)                                      # tick 1 due at 0, ends at 1
    assert p.observe(1, 1.9) == []                    # 0.9 s past its end: within one tick
    late = p.observe(3, 5.5)                          # tick 2 ends at 2, tick 3 at 3
    assert [k for k, _ in late] == [2, 3] and late[0][1] == pytest.approx(3.5)
    assert p.late_ticks == 2 and p.max_late_s == pytest.approx(3.5)
    assert p.behind_s(3, 5.5) == pytest.approx(2.5)
    assert p.observe(3, 9.0) == []                    # judged once


def test_real_time_is_speed_one():
    p = WallClockPacer(speed=1.0)
    p.start(0.0)
    assert p.grantable(29.9) == 3 and p.grantable(30.0) == 4


def test_pacing_starts_when_the_plants_place_completes_tick_0(tmp_path, monkeypatch):
    """The coordinator's origin is the plant's place's tick 0, not the slowest service's: with a
    command delay the building's clock runs while the controller makes its first decision, and
    an origin at the controller's tick 0 held the adapter a tick behind the building all day.
    A building paces itself: the origin is the least bound its reports give (tick k ends no
    earlier than origin + k periods), and the grants are not held back by the wall clock."""
    from bms_helpers import write_scenario
    from thermalsim.runtime.access import wire_limits
    from thermalsim.runtime.plan import build_plan
    from thermalsim.scenario import load_scenario
    from thermalsim.services.coordinator import core as coordinator_core

    bms_path, sim_path = write_scenario(tmp_path, "origin", delay=3)
    sc = load_scenario(bms_path)
    co = coordinator_core.Coordinator(sc, "r", bus=None, plan=build_plan(sc), limits=wire_limits(sc), progress=False)  # type: ignore[arg-type]
    assert co.pace_origin_service == "bms" and co.building_paces
    clock = iter([100.0, 100.25, 100.15])
    monkeypatch.setattr(coordinator_core.time, "monotonic", lambda: next(clock))
    co._note_pace_origin("controller", 0)          # not the plant's place: ignored (reads no clock)
    assert co.pace_origin_s is None
    co._note_pace_origin("bms", 0)                 # the adapter's tick 0 reported at t = 100 s
    co._note_pace_origin("bms", 1)                 # tick 1 at 100.25 s: bound 100.15 s, no better
    assert co.pace_origin_s == 100.0
    co._note_pace_origin("bms", 2)                 # tick 2 at 100.15 s: tick 0's report came late
    assert co.pace_origin_s == pytest.approx(99.95)
    co._pace(2, 100.4)                             # every service has tick 2 at t = 100.4 s
    assert co.pacer is not None and co.pacer.start_s == pytest.approx(99.95)
    co.pacer.reanchor(100.3)                       # later bounds never move it back
    assert co.pacer.start_s == pytest.approx(99.95)
    monkeypatch.setattr(coordinator_core.time, "monotonic", lambda: 100.4)
    assert co._until(2) == min(2 + 1 + co.window_ticks, sc.n_ticks)     # the building keeps the time

    # a simulated plant paced on the wall clock: tick 0's report is the origin, grants follow the clock
    text = sim_path.read_text() + '\n[pacing]\nmode = "wall-clock"\nspeed = 300.0\n'
    (tmp_path / "paced-sim.toml").write_text(text)
    ssc = load_scenario(tmp_path / "paced-sim.toml")
    co2 = coordinator_core.Coordinator(ssc, "r", bus=None, plan=build_plan(ssc), limits=wire_limits(ssc), progress=False)  # type: ignore[arg-type]
    assert co2.pace_origin_service == "plant" and not co2.building_paces
    clock2 = iter([100.0, 100.05])
    monkeypatch.setattr(coordinator_core.time, "monotonic", lambda: next(clock2))
    co2._note_pace_origin("plant", 0)
    co2._note_pace_origin("plant", 2)              # a simulated plant may run a tick ahead: no bound
    assert co2.pace_origin_s == 100.0
    co2._pace(0, 100.4)
    assert co2.pacer is not None and co2.pacer.start_s == 100.0
    monkeypatch.setattr(coordinator_core.time, "monotonic", lambda: 100.4)
    # tick k is due at 100 + (k - 1) 0.1 s: by 100.4 s ticks 0..5 are due and 6 granted (the lead)
    assert co2._until(0) == 7
