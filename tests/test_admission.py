"""Receiver admission (thermalsim/runtime/admission.py): the genuine message is kept; wrong
source, duplicate and out-of-window ticks are rejected and counted; a flood gives a bounded
number of reports."""
from __future__ import annotations

import dataclasses
import random

import pytest
from wire_samples import sample_message

from thermalsim.protocols import AhuCommand, ErrorReport, RoomStates, SpotCommand
from thermalsim.runtime.admission import OTHER, Admission, Reason, RejectionLog, summarise_counts

OWNERS = {"plant/rooms": "plant", "control/ahu": "controller", "spot/room1/command": "spot-room1",
          "svc/plant/error": "plant"}


def admission(first: int = 0, last: int = 10) -> Admission:
    a = Admission("run-a", OWNERS.get, repeatable=lambda s: s.startswith("svc/") and s.endswith("/error"))
    a.set_window(first, last)
    return a


def msg(cls: type, *, tick: int = 3, source: str, run_id: str = "run-a", seed: int = 0, **kw):
    base = sample_message(cls, rng=random.Random(seed))
    return dataclasses.replace(base, run_id=run_id, tick=tick, sim_time_s=30 * tick, source=source, **kw)


def test_genuine_messages_are_accepted_once_per_topic_and_tick() -> None:
    a = admission()
    assert a.admit("plant/rooms", msg(RoomStates, source="plant")).accepted
    assert a.admit("plant/rooms", msg(RoomStates, tick=4, source="plant")).accepted
    assert a.admit("control/ahu", msg(AhuCommand, source="controller")).accepted
    assert a.rejected() == 0


def test_a_forgery_first_then_the_genuine_message() -> None:
    """The issue's first row: a forged control/ahu (source 'controller') arriving before the
    genuine one. Under ACL the forger's put never arrives; if it did (stolen credentials of the
    controller), the first is kept - which is why phase B must not run without the ACL."""
    a = admission()
    forged = msg(AhuCommand, source="controller", seed=1, supply_temp_c=12.0)
    genuine = msg(AhuCommand, source="controller", seed=2, supply_temp_c=30.0)
    assert a.admit("control/ahu", forged).accepted
    v = a.admit("control/ahu", genuine)
    assert not v.accepted and v.reason is Reason.DUPLICATE and "conflicting" in v.detail
    assert a.counts[("controller", "control/ahu", "duplicate")] == 1


def test_wrong_source_is_rejected_and_the_owner_still_gets_through() -> None:
    a = admission()
    v = a.admit("plant/rooms", msg(RoomStates, source="spot-room1"))
    assert not v.accepted and v.reason is Reason.WRONG_SOURCE and "belongs to 'plant'" in v.detail
    assert a.admit("plant/rooms", msg(RoomStates, source="plant")).accepted
    assert a.counts == {("spot-room1", "plant/rooms", "wrong-source"): 1}


def test_identical_duplicate_is_counted_as_such() -> None:
    a = admission()
    m = msg(SpotCommand, source="spot-room1")
    assert a.admit("spot/room1/command", m).accepted
    v = a.admit("spot/room1/command", m)
    assert v.reason is Reason.DUPLICATE and "identical" in v.detail


@pytest.mark.parametrize("tick", [11, 10**9])
def test_ticks_beyond_the_window_are_rejected(tick: int) -> None:
    a = admission(0, 10)
    m = dataclasses.replace(msg(SpotCommand, source="spot-room1"), tick=tick)
    v = a.admit("spot/room1/command", m)
    assert v.reason is Reason.OUT_OF_WINDOW and a.rejected() == 1


def test_ticks_below_the_window_are_stale_not_rejections_and_events_are_never_stale() -> None:
    a = admission(5, 10)
    v = a.admit("spot/room1/command", msg(SpotCommand, tick=4, source="spot-room1"))
    assert v.reason is Reason.STALE and a.stale == 1 and a.rejected() == 0
    assert a.admit("svc/plant/error", msg(ErrorReport, tick=1, source="plant")).accepted
    # the source rule still comes first
    assert a.admit("spot/room1/command", msg(SpotCommand, tick=4, source="x")).reason is Reason.WRONG_SOURCE


def test_the_window_moves_and_memory_stays_bounded() -> None:
    a = admission(0, 2)
    for k in range(0, 1000):
        a.set_window(max(0, k - 2), k + 2)
        assert a.admit("plant/rooms", msg(RoomStates, tick=k, source="plant")).accepted
    assert len(a._seen) <= 5
    # an old tick is below the window (stale), not a fresh key
    assert a.admit("plant/rooms", msg(RoomStates, tick=3, source="plant")).reason is Reason.STALE
    with pytest.raises(ValueError):
        a.set_window(5, 4)


def test_wrong_run_and_unknown_topic() -> None:
    a = admission()
    assert a.admit("plant/rooms", msg(RoomStates, source="plant", run_id="other")).reason is Reason.WRONG_RUN
    assert a.admit("plant/secret", msg(RoomStates, source="plant")).reason is Reason.UNKNOWN_TOPIC


def test_repeatable_topics_skip_the_duplicate_rule_but_not_the_source_rule() -> None:
    a = admission()
    rep = msg(ErrorReport, source="plant")
    assert a.admit("svc/plant/error", rep).accepted and a.admit("svc/plant/error", rep).accepted
    assert a.admit("svc/plant/error", dataclasses.replace(rep, source="x")).reason is Reason.WRONG_SOURCE


def test_counts_do_not_grow_with_forged_source_names() -> None:
    a = admission()
    a.max_keys = 16
    for i in range(5000):
        a.admit("plant/rooms", msg(RoomStates, source=f"forger-{i}" + "x" * 500))
    assert len(a.counts) <= 17
    assert sum(a.counts.values()) == 5000
    assert a.counts[(OTHER, OTHER, "wrong-source")] == 5000 - 16
    assert all(len(src) <= 64 for src, _t, _r in a.counts)


def test_a_flood_of_90k_rejections_gives_a_bounded_number_of_reports() -> None:
    """The issue's flood: 90 k messages in 3 s gave 317,520 reports. Here 90 k rejections over
    three keys and 30 ticks give the first three per key and one summary per key per interval."""
    log = RejectionLog(first_n=3, interval=10, max_keys=64)
    reports, summaries = [], []
    keys = [("weather", "weather/actual", Reason.DUPLICATE), ("controller", "control/ahu", Reason.WRONG_SOURCE),
            ("x", "plant/rooms", Reason.OUT_OF_WINDOW)]
    for i in range(90_000):
        now = i // 3000                     # 30 ticks
        src, topic, reason = keys[i % 3]
        rep = log.record(src, topic, reason, "detail", now)
        if rep is not None:
            reports.append(rep)
        summaries += log.due(now)
    summaries += log.flush()
    assert len(reports) == 9
    assert [r.count for r in reports if r.source == "weather"] == [1, 2, 3]
    assert len(summaries) <= 3 * (30 // 10 + 1)
    assert sum(s.suppressed for s in summaries) + len(reports) == 90_000
    assert {s.total for s in summaries if s.source == "weather"} >= {30_000}
    assert any("more 'duplicate' rejections of messages from 'weather'" in s.text() for s in summaries)


def test_reports_stay_bounded_when_every_rejection_is_a_new_key() -> None:
    log = RejectionLog(first_n=3, interval=1000, max_keys=8, max_reports_per_interval=5)
    reports = [r for i in range(10_000) if (r := log.record(f"s{i}", f"t{i}", Reason.WRONG_SOURCE, "", 0))]
    assert len(reports) == 5
    assert len(log.totals) <= 8
    pending = log.flush()
    assert sum(s.suppressed for s in pending) == 10_000 - 5
    assert any(s.source == OTHER for s in pending)


def test_the_same_sequence_gives_the_same_reports() -> None:
    def run() -> list[object]:
        log, out = RejectionLog(first_n=2, interval=5), []
        rng = random.Random(3)
        for i in range(2000):
            r = log.record(rng.choice("abc"), rng.choice(("t1", "t2")), Reason.DUPLICATE, str(i), i // 100)
            out += [r] if r else []
            out += log.due(i // 100)
        return out + log.flush()
    assert run() == run()


def test_summary_lines() -> None:
    lines = summarise_counts([(("a", "t", "duplicate"), 3), (("b", "u", "wrong-source"), 10)])
    assert lines[0].split()[0] == "10" and "wrong-source" in lines[0]
