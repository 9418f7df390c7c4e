"""Receiver-side admission: which decoded messages a service accepts, and how rejections are
reported without letting a flood abort a run or fill a log.

Pure: no transport, no clock. A receiver hands every decoded message to ``Admission.admit``
with the topic suffix it arrived on; the verdict is *accept* or a rejection with a reason:

* ``wrong-run``      ``run_id`` is not this run's;
* ``unknown-topic``  no service owns the topic (it is in no declaration);
* ``wrong-source``   ``source`` is not the topic's owner;
* ``out-of-window``  the tick is beyond the window this receiver accepts now (no genuine
  publisher can have computed it yet);
* ``duplicate``      a message for this (topic, tick) was already accepted. The first one is
  kept; later copies are rejected and counted ("identical" or "conflicting").

A message of a tick *below* the window is ``stale``: the receiver has stepped past that tick
(a message on a topic it reads at other ticks only, or a late copy). It is dropped and counted
apart (``stale``), not as a rejection: in a clean run most receivers see many (the controller
reads ``plant/rooms`` every 10 min, but it arrives every tick). Event topics (``repeatable``)
are never stale: a recorder writes a late event with its next tick.

Why the first message on a topic is the genuine one: the ``source`` field is written by the
sender, so an authenticated Zenoh session does not prove it. The router's access control
(docs/security.md) lets only the owner's credentials put on the owner's keys, so a forger's
put never arrives; the source check then binds the field to the key: a message whose source
is not the key's owner is refused even if it did arrive. Together the first message that
arrives on an owned key, for a tick, is the owner's.

``RejectionLog`` turns rejections into reports: the first few per (source, topic, reason)
immediately, then one summary per interval with the count, over a bounded number of keys (a
forger controls ``source`` and could otherwise make every message a new key).
"""
from __future__ import annotations

import enum
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

#: longest source or topic text kept in a key or report (both can be attacker-chosen)
MAX_LABEL_CHARS = 64
#: source and topic of the shared key that counts rejections beyond the tracked keys
OTHER = "(other)"


class Reason(str, enum.Enum):
    WRONG_RUN = "wrong-run"
    UNKNOWN_TOPIC = "unknown-topic"
    WRONG_SOURCE = "wrong-source"
    OUT_OF_WINDOW = "out-of-window"
    DUPLICATE = "duplicate"
    MALFORMED = "malformed"          # the codec's ProtocolError, counted here too
    STALE = "stale"                  # below the window: dropped, counted apart (not a rejection)


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    reason: Reason | None = None
    detail: str = ""


ACCEPT = Verdict(True)


def _label(text: Any) -> str:
    s = text if isinstance(text, str) else repr(type(text))
    return s if len(s) <= MAX_LABEL_CHARS else s[: MAX_LABEL_CHARS - 1] + "…"


@dataclass
class Admission:
    """Admission rules of one receiver.

    ``owner_of(topic_suffix)``: the service that owns a topic, or None (from the service
    declarations: ``RunGraph.owner_of``). ``repeatable(topic_suffix)``: topics that may carry
    several messages per tick (error reports, diagnostics); the duplicate and stale rules skip
    them. The window is inclusive and moves with ``set_window``; what falls below it is
    forgotten, so memory stays bounded.
    """

    run_id: str
    owner_of: Callable[[str], str | None]
    repeatable: Callable[[str], bool] = lambda _suffix: False
    first_tick: int = 0
    last_tick: int = 0
    #: distinct (source, topic, reason) counted one by one; beyond, source and topic are "(other)"
    max_keys: int = 256
    counts: Counter[tuple[str, str, str]] = field(default_factory=Counter)
    #: messages below the window (dropped, not rejections)
    stale: int = 0
    #: tick -> topic -> fingerprint of the accepted message (ticks of the window only)
    _seen: dict[int, dict[str, int]] = field(default_factory=dict)

    def set_window(self, first_tick: int, last_tick: int) -> None:
        """Accept ticks first..last from now on; forget accepted keys below ``first_tick``."""
        if first_tick > last_tick:
            raise ValueError(f"empty tick window {first_tick}..{last_tick}")
        if first_tick > self.first_tick and self._seen:
            if first_tick - self.first_tick < len(self._seen):
                for k in range(self.first_tick, first_tick):
                    self._seen.pop(k, None)
            else:
                self._seen = {k: v for k, v in self._seen.items() if k >= first_tick}
        self.first_tick, self.last_tick = first_tick, last_tick

    def admit(self, suffix: str, msg: Any, fingerprint: int | None = None) -> Verdict:
        """Accept ``msg`` (arrived on ``suffix``) or say why not; every rejection is counted.
        ``fingerprint``: tells an identical duplicate from a conflicting one (default
        ``hash(msg)``; a receiver passes the hash of the bytes it received, which is cheaper)."""
        verdict = self._judge(suffix, msg, fingerprint)
        if not verdict.accepted:
            if verdict.reason is Reason.STALE:
                self.stale += 1
            else:
                self.count(getattr(msg, "source", "?"), suffix, verdict.reason)   # type: ignore[arg-type]
        return verdict

    def count(self, source: Any, suffix: str, reason: Reason) -> None:
        """Count a rejection (also one the codec made: ``Reason.MALFORMED``)."""
        key = (_label(source), _label(suffix), reason.value)
        if key not in self.counts and len(self.counts) >= self.max_keys:
            key = (OTHER, OTHER, reason.value)
        self.counts[key] += 1

    def rejected(self) -> int:
        return sum(self.counts.values())

    def _judge(self, suffix: str, msg: Any, fingerprint: int | None) -> Verdict:
        if msg.run_id != self.run_id:
            return Verdict(False, Reason.WRONG_RUN, f"run {_label(msg.run_id)!r}, not {self.run_id!r}")
        owner = self.owner_of(suffix)
        if owner is None:
            return Verdict(False, Reason.UNKNOWN_TOPIC, f"no service publishes {_label(suffix)!r}")
        if msg.source != owner:
            return Verdict(False, Reason.WRONG_SOURCE, f"source {_label(msg.source)!r}; {suffix} belongs to {owner!r}")
        tick = msg.tick
        if tick > self.last_tick:
            return Verdict(False, Reason.OUT_OF_WINDOW,
                           f"tick {tick} is beyond the accepted {self.first_tick}..{self.last_tick}")
        if self.repeatable(suffix):
            return ACCEPT
        if tick < self.first_tick:
            return Verdict(False, Reason.STALE, f"tick {tick} is below the window {self.first_tick}..{self.last_tick}")
        bucket = self._seen.get(tick)
        if bucket is None:
            bucket = self._seen[tick] = {}
        fp = hash(msg) if fingerprint is None else fingerprint
        first = bucket.get(suffix)
        if first is not None:
            same = "identical" if first == fp else "conflicting"
            return Verdict(False, Reason.DUPLICATE, f"{same} second message for tick {tick}; the first is kept")
        bucket[suffix] = fp
        return ACCEPT


# -- reporting -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Report:
    """One rejection to report now (the first few of a key)."""

    source: str
    topic: str
    reason: str
    detail: str
    count: int                 # rejections of this key so far, this one included


@dataclass(frozen=True)
class Summary:
    """Rejections of one key that were counted but not reported since the last summary."""

    source: str
    topic: str
    reason: str
    suppressed: int
    total: int

    def text(self) -> str:
        return (f"{self.suppressed} more '{self.reason}' rejections of messages from {self.source!r} on "
                f"{self.topic!r} (total {self.total})")



@dataclass
class RejectionLog:
    """Rate-limited, summarised rejection reports.

    ``first_n`` rejections per (source, topic, reason) are reported as they happen; later ones
    are counted and summarised by ``due(now)`` once ``interval`` has passed since the key's
    last summary (``now`` is the caller's clock: ticks for anything that goes into a recording,
    so reports stay deterministic for a given message sequence). At most ``max_keys`` keys are
    tracked; rejections beyond them share one key with source and topic ``(other)``. At most
    ``max_reports_per_interval`` immediate reports are made per interval over all keys.
    """

    first_n: int = 3
    interval: float = 120.0
    max_keys: int = 64
    max_reports_per_interval: int = 32
    totals: Counter[tuple[str, str, str]] = field(default_factory=Counter)
    _unreported: Counter[tuple[str, str, str]] = field(default_factory=Counter)
    _last_summary: dict[tuple[str, str, str], float] = field(default_factory=dict)
    _window_start: float | None = None
    _reports_in_window: int = 0

    def record(self, source: Any, topic: str, reason: Reason | str, detail: str, now: float) -> Report | None:
        """Count one rejection; return a report to emit now, or None (it will be summarised)."""
        key = self._key(_label(source), _label(topic), reason.value if isinstance(reason, Reason) else str(reason))
        self.totals[key] += 1
        self._last_summary.setdefault(key, now)
        if self._window_start is None or now - self._window_start >= self.interval:
            self._window_start, self._reports_in_window = now, 0
        if self.totals[key] <= self.first_n and self._reports_in_window < self.max_reports_per_interval:
            self._reports_in_window += 1
            return Report(*key, detail[:300], self.totals[key])
        self._unreported[key] += 1
        return None

    @property
    def pending(self) -> bool:
        """Rejections counted but not yet reported or summarised."""
        return bool(self._unreported)

    def due(self, now: float) -> list[Summary]:
        """Summaries of keys with unreported rejections whose interval has passed."""
        out = []
        for key in sorted(self._unreported):
            if now - self._last_summary[key] >= self.interval:
                out.append(self._summarise(key))
                self._last_summary[key] = now
        return out

    def flush(self) -> list[Summary]:
        """Every pending summary (at the end of a run)."""
        return [self._summarise(key) for key in sorted(self._unreported)]

    def _summarise(self, key: tuple[str, str, str]) -> Summary:
        n = self._unreported.pop(key)
        return Summary(*key, suppressed=n, total=self.totals[key])

    def _key(self, source: str, topic: str, reason: str) -> tuple[str, str, str]:
        key = (source, topic, reason)
        if key in self.totals or len(self.totals) < self.max_keys - 1:
            return key
        return (OTHER, OTHER, reason)


def summarise_counts(counts: Iterable[tuple[tuple[str, str, str], int]]) -> list[str]:
    """Lines for a run's end: one per (source, topic, reason), largest first."""
    return [f"{n:>8}  {reason:<14} source {src!r} on {topic!r}"
            for (src, topic, reason), n in sorted(counts, key=lambda kv: (-kv[1], kv[0]))]
