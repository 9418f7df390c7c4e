"""What a service's process does with each message before its core sees it (docs/security.md).

1. decode with the run's wire limits (``thermalsim.protocols.limits``): any byte string
   becomes a message or a ``ProtocolError`` (``malformed``);
2. admission (``thermalsim.runtime.admission``): the run, the topic's owner, the ``source``
   field, the tick window (nothing further ahead than any genuine publisher can be - the
   coordinator's run-ahead window - and below it is stale), and
   one message per (topic, tick) - the first is kept, a later copy is a ``duplicate``;
3. every refusal goes through one ``RejectionLog``: the first three per (source, topic,
   reason) are reported at once, then one summary per interval with the count, so a flood
   gives a handful of reports, never one per message.

The clock (``clock/grant``, ``clock/control``) belongs to the coordinator, which is not a row
of the services table: its messages are checked here by source and run.

Pure: no transport and no wall clock - the reports' clock is the receiver's tick, so what a
recorder writes about refused messages depends only on what it was sent.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from thermalsim.protocols import ProtocolError, decode
from thermalsim.protocols.limits import WireLimits
from thermalsim.runtime.admission import Admission, Reason, RejectionLog, Report, Summary
from thermalsim.runtime.declare import COORDINATOR
from thermalsim.runtime.graph import RunGraph

#: the source label of a message that could not be decoded (its source is unknown)
UNDECODED = "?"


@dataclass(frozen=True)
class Refusal:
    """A refused message to report now (the first few of its key) - or a summary."""

    topic: str
    text: str


@dataclass
class Receiver:
    """The receiving rules of one service's process.

    ``records_all``: a recorder (the logger). A stale message on a scheduled topic is then a
    late copy of a tick already written - refused as a duplicate - whereas any other receiver
    just drops it (it stepped past a tick it did not need).
    """

    name: str
    run_id: str
    graph: RunGraph
    limits: WireLimits
    records_all: bool = False
    log: RejectionLog = field(default_factory=RejectionLog)

    def __post_init__(self) -> None:
        events = frozenset(t for t, o in self.graph.outputs.items() if o.rate is None)
        self.admission = Admission(self.run_id, self.graph.owner_of, repeatable=events.__contains__)

    def set_window(self, first_tick: int, last_tick: int) -> None:
        """Ticks first..last are accepted; below is stale, beyond is refused."""
        self.admission.set_window(first_tick, max(first_tick, last_tick))

    # -- one message ---------------------------------------------------------------------------
    def accept(self, suffix: str, cls: type, payload: bytes, now_tick: int) -> tuple[Any | None, Refusal | None]:
        """The decoded message if it is admitted, else None and (maybe) a report to make now."""
        try:
            msg: Any = decode(payload, cls, limits=self.limits)
        except ProtocolError as exc:
            self.admission.count(UNDECODED, suffix, Reason.MALFORMED)
            return None, self.refuse(UNDECODED, suffix, Reason.MALFORMED, str(exc), now_tick)
        verdict = self.admission.admit(suffix, msg, hash(payload))
        if verdict.accepted:
            return msg, None
        reason = verdict.reason
        if reason is Reason.STALE:
            if not self.records_all:
                return None, None
            reason = Reason.DUPLICATE
            self.admission.count(msg.source, suffix, reason)
            return None, self.refuse(msg.source, suffix, reason, f"tick {msg.tick} is already recorded; the "
                                                                 "first message is kept", now_tick)
        assert reason is not None
        return None, self.refuse(msg.source, suffix, reason, verdict.detail, now_tick)

    def accept_clock(self, suffix: str, cls: type, payload: bytes, now_tick: int) -> tuple[Any | None, Refusal | None]:
        """A grant or run control: only this run's coordinator may send one."""
        try:
            msg: Any = decode(payload, cls, limits=self.limits)
        except ProtocolError as exc:
            self.admission.count(UNDECODED, suffix, Reason.MALFORMED)
            return None, self.refuse(UNDECODED, suffix, Reason.MALFORMED, str(exc), now_tick)
        if msg.run_id != self.run_id:
            reason, detail = Reason.WRONG_RUN, f"run {msg.run_id[:64]!r}, not {self.run_id!r}"
        elif msg.source != COORDINATOR:
            reason, detail = Reason.WRONG_SOURCE, f"source {msg.source[:64]!r}; {suffix} belongs to {COORDINATOR!r}"
        else:
            return msg, None
        self.admission.count(msg.source, suffix, reason)
        return None, self.refuse(msg.source, suffix, reason, detail, now_tick)

    def unknown_topic(self, key: str, now_tick: int) -> Refusal | None:
        self.admission.count(UNDECODED, key, Reason.UNKNOWN_TOPIC)
        return self.refuse(UNDECODED, key, Reason.UNKNOWN_TOPIC, "no message type for this key", now_tick)

    # -- reports -------------------------------------------------------------------------------
    def refuse(self, source: str, topic: str, reason: Reason, detail: str, now_tick: int) -> Refusal | None:
        rep: Report | None = self.log.record(source, topic, reason, detail, float(now_tick))
        if rep is None:
            return None
        return Refusal(topic, f"{reason.value} (from {rep.source!r}, #{rep.count}): {rep.detail}")

    def summaries(self, now_tick: int) -> list[Refusal]:
        """Summaries whose interval has passed (call as the receiver's tick moves on)."""
        return [_summary(s) for s in self.log.due(float(now_tick))] if self.log.pending else []

    def flush(self) -> list[Refusal]:
        """Every pending summary (at the end of a run)."""
        return [_summary(s) for s in self.log.flush()]

    def totals(self) -> list[tuple[tuple[str, str, str], int]]:
        return list(self.log.totals.items())


def _summary(s: Summary) -> Refusal:
    return Refusal(s.topic, s.text())
