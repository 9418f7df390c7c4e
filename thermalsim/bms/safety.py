"""The safety rules of the BMS adapter as pure functions and small state machines (docs/bms.md).

* ``clamp_write``: every command is clamped into the point's safe bounds, then moved at most
  ``max_rate_per_min`` per minute of run time from the last value written; each clamp is
  described so that it can be recorded (``AhuState.clipped``).
* ``ReadingGuard``: a reading that is missing, NaN, outside the point's plausible range,
  flagged by the device (out of service, fault) or unchanged for ``stale_after_s`` (a stuck
  sensor) is a fault named by point; the last good value stands in for at most
  ``max_hold_ticks`` ticks, after which the fault is fatal (the adapter relinquishes every
  point and stops, handing the building back to its own control).
* ``Watchdog``: fires when no controller command has arrived for its timeout.

Units: bus units of the point's field; times in seconds (run time for rates and staleness,
``time.monotonic`` wall time for the watchdog).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from thermalsim.bms.pointmap import Point


@dataclass(frozen=True)
class Clamped:
    """A command after the safety rules: the value to write and what was changed (empty if nothing)."""

    value: float
    notes: tuple[str, ...] = ()


def clamp_write(point: Point, requested: float, previous: float | None, elapsed_s: float | None) -> Clamped:
    """Clamp ``requested`` into [point.min, point.max], then limit the move from ``previous``
    (the value last written, None before the first write) to ``max_rate_per_min`` per minute of
    ``elapsed_s`` [s]. A NaN request keeps ``previous`` (or the lower bound if there is none)."""
    notes: list[str] = []
    if not math.isfinite(requested):
        fallback = previous if previous is not None else point.min
        return Clamped(fallback, (f"{point.field} {requested!r} refused, kept {fallback:.4g}",))
    value = requested
    if value < point.min or value > point.max:
        value = min(max(value, point.min), point.max)
        notes.append(f"{point.field} {requested:.4g}->{value:.4g} (bounds [{point.min:g}, {point.max:g}])")
    if point.max_rate_per_min is not None and previous is not None and elapsed_s is not None:
        step = point.max_rate_per_min * max(elapsed_s, 0.0) / 60.0
        if abs(value - previous) > step + 1e-12:
            limited = previous + math.copysign(step, value - previous)
            notes.append(f"{point.field} {value:.4g}->{limited:.4g} (rate {point.max_rate_per_min:g}/min "
                         f"from {previous:.4g})")
            value = limited
    return Clamped(value, tuple(notes))


@dataclass(frozen=True)
class Reading:
    """One point's answer: its value in the bus unit (None if the device gave none) and the
    device's own verdict (status flags: fault / out of service), or the error it returned."""

    value: float | None
    error: str = ""
    flagged: str = ""             # e.g. "out-of-service", "fault"


@dataclass(frozen=True)
class Verdict:
    value: float | None           # what to publish (the reading, or the last good value)
    fault: str = ""               # '' if the reading is good
    fatal: bool = False           # held too long (or never good): stop and hand the building back


@dataclass
class ReadingGuard:
    """Fault detection for one read point (see the module docstring)."""

    point: Point
    max_hold_ticks: int
    last_good: float | None = None
    last_raw: float | None = None
    unchanged_since_s: float = 0.0
    bad_ticks: int = 0
    stale_reported: bool = field(default=False)

    def check(self, reading: Reading, now_s: float) -> Verdict:
        """Judge a reading taken at run time ``now_s`` [s]."""
        p = self.point
        v = reading.value
        fault = ""
        if reading.error:
            fault = f"{p.name}: no reading ({reading.error})"
        elif v is None or not math.isfinite(v):
            fault = f"{p.name}: reading is {v!r}"
        elif reading.flagged:
            fault = f"{p.name}: the device flags it {reading.flagged} (value {v:.4g})"
        elif not p.valid_min <= v <= p.valid_max:
            fault = f"{p.name}: reads {v:.4g}, outside its plausible range [{p.valid_min:g}, {p.valid_max:g}]"
        else:
            if self.last_raw is None or v != self.last_raw:
                self.last_raw, self.unchanged_since_s = v, now_s
            elif p.stale_after_s is not None and now_s - self.unchanged_since_s >= p.stale_after_s:
                fault = (f"{p.name}: unchanged at {v:.6g} for {now_s - self.unchanged_since_s:.0f} s "
                         f"(stale_after_s {p.stale_after_s:g}: a stuck sensor?)")
        if not fault:
            self.bad_ticks = 0
            self.last_good = v
            return Verdict(v)
        self.bad_ticks += 1
        if self.last_good is None or self.bad_ticks > self.max_hold_ticks:
            why = "no good reading yet" if self.last_good is None else \
                f"bad for {self.bad_ticks} ticks (readings.max_hold_ticks {self.max_hold_ticks})"
            return Verdict(self.last_good, f"{fault}; {why}", fatal=True)
        return Verdict(self.last_good, f"{fault}; holding the last good value {self.last_good:.6g} "
                                       f"({self.bad_ticks}/{self.max_hold_ticks} ticks)")


@dataclass
class Watchdog:
    """Fires when no controller command has arrived for ``timeout_s`` of wall time [s]."""

    timeout_s: float
    last_command_s: float | None = None
    fired: bool = False

    def command(self, now_s: float) -> bool:
        """A command arrived; True if the watchdog had fired (control is taken back)."""
        was = self.fired
        self.last_command_s, self.fired = now_s, False
        return was

    def due(self, now_s: float) -> bool:
        """True once, when the timeout passes without a command (armed by the first command)."""
        if self.fired or self.last_command_s is None:
            return False
        if now_s - self.last_command_s > self.timeout_s:
            self.fired = True
            return True
        return False
