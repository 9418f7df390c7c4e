"""Wall-clock pacing of a run (a real building, or a virtual one at a speed-up factor).

With ``[pacing] mode = "wall-clock"`` the wall clock is followed from the moment the service
in the plant's place has completed tick 0 (with ``command_delay_ticks = 0`` it has taken the
first command, so a controller's first decision - seconds to build - is start-up, not
lateness; with a delay the building's clock is already running and a slow first decision is
late): tick k >= 1 is due ``(k - 1) * 30 s / speed`` after that moment (speed 1: real time;
the coordinator passes the moment to ``start``), and the coordinator never
grants a tick before it is due. Pacing holds a run back, it cannot make one faster: a tick the services complete more
than one tick period after its end on the wall clock is *late* - counted, logged, published on
``clock/pacing`` (recorded, so the recording's KPIs carry it) - never silently absorbed. One
period of slack because the plant's place reports a tick at its end (a building's meters
cover the tick only once it is over) and the logger records it after that.

When the plant's place is a building (the BMS adapter: no model state), the building keeps the
time - the adapter waits for the end of each tick on the building's clock - and the coordinator
only measures: grants are not held back (a second clock would only hold the adapter behind its
building), and the origin is the earliest bound the adapter's reports give (tick k ends no
earlier than origin + k periods). Otherwise (a simulated plant paced on the wall clock):

The grant leads the due time by ``LEAD_TICKS`` (one tick): tick k may be computed from one
period before it is due, so the services downstream of the plant have their tick-k messages
ready when it starts tick k; a simulated plant paced on the wall clock runs at most one tick
ahead of it.

Pure bookkeeping: the caller passes the clock readings (``time.monotonic``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

#: how many ticks the grant runs ahead of the wall clock (see the module docstring)
LEAD_TICKS = 1


@dataclass
class WallClockPacer:
    """Due times and lateness of ticks (see the module docstring)."""

    speed: float                  # simulated seconds per wall-clock second
    tick_s: float = 30.0          # simulated length of a tick [s]
    start_s: float | None = None  # wall time tick 0 was released [s]
    late_ticks: int = 0
    max_late_s: float = 0.0
    checked_through: int = -1     # ticks already judged
    first_late: list[tuple[int, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"pacing speed must be > 0, got {self.speed}")

    @property
    def period_s(self) -> float:
        """Wall-clock length of one tick [s]."""
        return self.tick_s / self.speed

    def start(self, now_s: float) -> None:
        """Tick 0 is complete at ``now_s``: tick 1 is due now."""
        self.start_s = now_s
        self.checked_through = max(self.checked_through, 0)

    def reanchor(self, start_s: float) -> None:
        """Move the origin earlier (a better estimate of when tick 0 ended); ticks already judged
        keep their verdicts."""
        if self.start_s is None or start_s < self.start_s:
            self.start_s = start_s

    @property
    def started(self) -> bool:
        return self.start_s is not None

    def due_s(self, tick: int) -> float:
        """Wall time tick ``tick`` (>= 1) is due to start [s]; tick 0 counts as due one period earlier."""
        if self.start_s is None:
            raise RuntimeError("the pacer has not started")
        return self.start_s + (tick - 1) * self.period_s

    def grantable(self, now_s: float) -> int:
        """How many ticks may be computed by ``now_s`` (ticks 0 .. n-1): the ticks due, plus
        ``LEAD_TICKS``; before the pacer starts, tick 0 (and the lead)."""
        if self.start_s is None:
            return 1 + LEAD_TICKS
        return int(math.floor((now_s - self.start_s) / self.period_s + 1e-9)) + 2 + LEAD_TICKS

    def until_next_s(self, now_s: float) -> float:
        """Wall seconds until the next tick is due."""
        if self.start_s is None:
            return 0.1
        return max(self.due_s(self.grantable(now_s) - LEAD_TICKS) - now_s, 0.0)

    def behind_s(self, done_through: int, now_s: float) -> float:
        """How far the run is behind the wall clock: now minus the end of the last completed tick."""
        if self.start_s is None:
            return 0.0
        return now_s - self.due_s(done_through + 1)

    def observe(self, done_through: int, now_s: float) -> list[tuple[int, float]]:
        """Ticks up to ``done_through`` are complete at ``now_s``: judge the new ones; returns the
        late ones as (tick, seconds past the end of the tick)."""
        late: list[tuple[int, float]] = []
        if self.start_s is None:
            return late
        for k in range(self.checked_through + 1, done_through + 1):
            past_end = now_s - self.due_s(k + 1)
            if past_end > self.period_s:
                late.append((k, past_end))
                self.late_ticks += 1
                self.max_late_s = max(self.max_late_s, past_end)
                if len(self.first_late) < 10:
                    self.first_late.append((k, past_end))
        self.checked_through = max(self.checked_through, done_through)
        return late
