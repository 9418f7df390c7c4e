"""The progress deadline (thermalsim/runtime/progress.py): the wedged service is named, its
waiting peers are not blamed, a long MPC decision within its declared time is no stall."""
from __future__ import annotations

import pytest

from thermalsim.runtime.progress import Dependency, ProgressWatch, deadlines

D = Dependency
#: the run's dataflow in miniature: the plant's state at t_k needs its own tick k-1; spot and
#: controller need the plant's and occupancy's tick k; the plant's step needs spot and controller
NEEDS = {
    "weather": [], "occupancy": [],
    "spot-room1": [D("occupancy"), D("plant", 1)],
    "controller": [D("weather"), D("occupancy"), D("plant", 1)],
    "plant": [D("weather"), D("occupancy"), D("spot-room1"), D("controller")],
    "logger": [D("plant"), D("controller"), D("spot-room1"), D("weather"), D("occupancy")],
}
ORDER = ["weather", "occupancy", "spot-room1", "controller", "plant", "logger"]


def watch(longest_controller_s: float = 0.0, max_ahead: int = 2) -> ProgressWatch:
    return ProgressWatch(NEEDS, deadlines(list(NEEDS), {"controller": longest_controller_s}, grace_s=10.0),
                         n_ticks=100, start_s=0.0, max_ahead=max_ahead)


def advance(w: ProgressWatch, now: float, skip: frozenset[str] = frozenset(), until_tick: int = 99) -> float:
    """Let every service (but ``skip``) finish whatever it can, in a pipelined fashion."""
    moved = True
    while moved:
        moved = False
        for s in ORDER:
            if s not in skip and w.ready(s) and w.done[s] < until_tick:
                now += 0.01
                w.finished(s, w.done[s] + 1, now)
                moved = True
    return now


def test_a_clean_run_never_stalls_and_completes() -> None:
    w = watch()
    now = 0.0
    for k in range(100):
        now = advance(w, now, until_tick=k)
        assert w.check(now) is None
    assert w.complete()
    assert w.check(now + 1e6) is None             # nothing is ready after the last tick


def test_a_wedged_controller_is_named_within_the_deadline_and_peers_are_waiting() -> None:
    w = watch()
    now = advance(w, 0.0, until_tick=4)
    now = advance(w, now, skip=frozenset({"controller"}))          # controller hangs at tick 5
    assert w.check(now + 9.9) is None
    stall = w.check(now + 10.5)
    assert stall is not None and stall.wedged == ("controller",)
    assert stall.next_tick["controller"] == 5
    assert set(stall.waiting) == {"plant", "logger", "spot-room1"}  # spot needs the plant's next state
    assert "weather" not in stall.waiting and "weather" not in stall.wedged   # held by the run-ahead bound
    assert "controller has had every input for tick 5" in stall.message()


def test_the_stopped_process_is_blamed_not_the_first_peer_to_notice() -> None:
    """SIGSTOP of the plant: everyone else stops too (they wait for its state), yet only the
    plant had all its inputs."""
    w = watch()
    now = advance(w, 0.0, until_tick=6)
    now = advance(w, now, skip=frozenset({"plant"}))
    stall = w.check(now + 30)
    assert stall is not None and stall.wedged == ("plant",)
    assert set(stall.waiting) == {"logger", "spot-room1", "controller"}


def test_a_long_decision_within_the_declared_longest_is_not_a_stall() -> None:
    w = watch(longest_controller_s=60.0)
    now = advance(w, 0.0, until_tick=2)
    now = advance(w, now, skip=frozenset({"controller"}))
    assert w.check(now + 69.5) is None          # 60 s decision + 10 s grace
    assert w.check(now + 70.5).wedged == ("controller",)  # type: ignore[union-attr]
    w.finished("controller", 3, now + 71.0)
    assert w.check(now + 71.0) is None


def test_without_a_run_ahead_bound_sources_that_do_not_move_are_named() -> None:
    """The watch cannot tell a held source from a wedged one unless the bound is declared."""
    w = watch(max_ahead=None)  # type: ignore[arg-type]
    now = advance(w, 0.0, until_tick=3)
    stall = w.check(now + 11)
    assert stall is not None and {"weather", "occupancy"} <= set(stall.wedged)


def test_bad_declarations_are_refused() -> None:
    with pytest.raises(ValueError, match="not a service"):
        ProgressWatch({"a": [D("b")]}, {"a": 1.0}, n_ticks=1, start_s=0.0)
    with pytest.raises(ValueError, match="no deadline"):
        ProgressWatch({"a": []}, {}, n_ticks=1, start_s=0.0)
    with pytest.raises(ValueError, match="unknown services"):
        deadlines(["a"], {"b": 1.0})
