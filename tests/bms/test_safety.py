"""The safety rules, hand-computed: clamp to bounds, rate limit per minute of run time, reading
faults by point name with a bounded hold, the watchdog."""
from __future__ import annotations

import math

import pytest

from thermalsim.bms.pointmap import Point
from thermalsim.bms.safety import Reading, ReadingGuard, Watchdog, clamp_write


def command(**kw) -> Point:
    base = dict(field="ahu.supply_temp_sp_c", template="ahu.supply_temp_sp_c", object_type="analogValue",
                instance=1, prop="presentValue", unit="degreesCelsius", index=0, min=12.0, max=35.0)
    base.update(kw)
    return Point(**base)


def sensor(**kw) -> Point:
    base = dict(field="rooms.room1.t_room_c", template="rooms.<room>.t_room_c", object_type="analogInput",
                instance=1, prop="presentValue", unit="degreesCelsius", index=0, valid_min=0.0, valid_max=45.0)
    base.update(kw)
    return Point(**base)


def test_bounds_clamp_and_say_so():
    c = clamp_write(command(), 40.0, None, None)
    assert c.value == 35.0 and "40->35" in c.notes[0] and "bounds [12, 35]" in c.notes[0]
    assert clamp_write(command(), 20.0, None, None) == clamp_write(command(), 20.0, 19.0, 30.0)
    assert clamp_write(command(), 20.0, 19.0, 30.0).notes == ()


def test_rate_limit_per_minute_of_run_time():
    p = command(max_rate_per_min=2.0)
    # 30 s at 2 K/min: at most 1 K from the last value written
    c = clamp_write(p, 30.0, 20.0, 30.0)
    assert c.value == pytest.approx(21.0) and "rate 2/min" in c.notes[0]
    assert clamp_write(p, 10.0, 20.0, 90.0).value == pytest.approx(17.0)        # bound first (12), then 3 K down
    assert clamp_write(p, 40.0, 34.5, 30.0).value == pytest.approx(35.0)        # bound 35 within the step
    assert clamp_write(p, 30.0, None, None).value == 30.0                       # the first write is not limited


def test_a_nan_command_keeps_the_last_value():
    c = clamp_write(command(), math.nan, 22.0, 30.0)
    assert c.value == 22.0 and "refused" in c.notes[0]


def test_reading_faults_are_named_held_then_fatal():
    g = ReadingGuard(sensor(), max_hold_ticks=2)
    assert g.check(Reading(21.0), 0).fault == ""
    v = g.check(Reading(math.nan), 30)
    assert v.value == 21.0 and "rooms.room1.t_room_c (analogInput:1)" in v.fault and not v.fatal
    v = g.check(Reading(99.0), 60)
    assert "outside its plausible range [0, 45]" in v.fault and v.value == 21.0 and not v.fatal
    v = g.check(Reading(None, error="no-response"), 90)
    assert v.fatal and "bad for 3 ticks" in v.fault
    g2 = ReadingGuard(sensor(), max_hold_ticks=5)
    v = g2.check(Reading(21.0, flagged="out-of-service"), 0)
    assert v.fatal and "no good reading yet" in v.fault and "out-of-service" in v.fault


def test_a_stuck_sensor_is_a_fault_after_stale_after_s():
    g = ReadingGuard(sensor(stale_after_s=600.0), max_hold_ticks=100)
    for t in range(0, 600, 30):
        assert g.check(Reading(21.5), t).fault == ""
    v = g.check(Reading(21.5), 600)
    assert "unchanged at 21.5 for 600 s" in v.fault
    assert g.check(Reading(21.6), 630).fault == ""          # it moves again: fine


def test_watchdog_fires_once_after_its_timeout_and_rearms_on_a_command():
    w = Watchdog(timeout_s=2.0)
    assert not w.due(100.0)                                   # not armed before the first command
    assert w.command(0.0) is False
    assert not w.due(2.0) and w.due(2.01) and not w.due(5.0)
    assert w.command(6.0) is True                             # control taken back
    assert not w.due(7.0)
