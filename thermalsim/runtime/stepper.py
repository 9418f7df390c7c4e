"""Stepping one service core from its declaration - the same code in both run modes.

A ``Stepper`` holds a core, its (resolved) declaration and the messages it has received, and
advances the core tick by tick: ``release(k)``, then ``step(k)`` as soon as every input the
declaration requires at tick k is in, then on to k + 1, up to the coordinator's grant. No
barrier: a service runs as far as its inputs allow (the plant/SPOT loop sets the pace; the
weather and occupancy sources run ahead within the grant). The transport (Zenoh in
thermalsim.runtime.shell, a loop in thermalsim.runtime.inprocess) only calls ``offer`` and
``advance``.
"""
from __future__ import annotations

import logging
from typing import Any

from thermalsim.protocols import ErrorReport, encode
from thermalsim.runtime.core import Outbound, RecorderCore, ServiceCore, TickInputs
from thermalsim.runtime.declare import ServiceSpec

log = logging.getLogger(__name__)

#: a recorded message as the recorder keeps it: (topic suffix, message type, bytes, sim_time_s)
Record = tuple[str, type, bytes, int]


class Rejected(ValueError):
    """A received message was refused (duplicate, out of the run's ticks, not owned, ...)."""


class Stepper:
    """Advances one core (see the module docstring)."""

    def __init__(self, core: ServiceCore, spec: ServiceSpec, n_ticks: int, tick_s: int = 30, *,
                 inbox: dict[int, dict[str, Any]] | None = None):
        """``inbox``: messages by tick and topic shared with other steppers of the same process
        (the in-process driver fills it once per message and drops the ticks no one needs any
        more); without it the stepper keeps its own, filled by ``offer``."""
        self.core = core
        self.spec = spec
        self.name = spec.name
        self.n_ticks = n_ticks
        self.tick_s = tick_s
        self.next_tick = 0
        self.released = False
        self.records_all = spec.records_all
        self._by_tick: dict[int, dict[str, Any]] = {} if inbox is None else inbox
        self._owns_inbox = inbox is None
        #: a recorder's records by tick, written when it steps the tick
        self.records: dict[int, list[Record]] = {}
        self._keep = spec.max_lag_ticks
        # the readiness rule of every tick, precomputed from the declaration
        self._period = spec.period_ticks
        self._schedule = _schedule(spec, self._keep, self._period)
        # the same rule grouped by lag, as ``advance`` tests it: one tick's bucket per lag
        self._ready_schedule = _by_lag(self._schedule)
        self._outputs = {o.topic for o in spec.outputs}
        self._inputs = {i.topic for i in spec.inputs}
        self._allowed = frozenset((i.topic, i.lag_ticks) for i in spec.inputs)
        self._now = frozenset(i.topic for i in spec.inputs if i.lag_ticks == 0)
        self._tick_inputs = TickInputs(0, self._by_tick, self._allowed, None, self._now)
        #: something arrived since ``advance`` last stopped for want of inputs
        self.fresh = True
        # a core that keeps ServiceCore's release (it publishes nothing then) is not called for it
        self._releases = getattr(type(core), "release", ServiceCore.release) is not ServiceCore.release
        self._steps = getattr(type(core), "step", ServiceCore.step) is not ServiceCore.step   # (sources do not)
        if self.records_all:
            self.offer = self._record_offer          # type: ignore[method-assign]  # a recorder keeps all
        #: the grant it last advanced to (a driver's bookkeeping)
        self.granted = -1
        # what ``advance`` reads on every call, in one attribute (none of it changes)
        self._fixed = (core, self._by_tick, self._keep, self.records_all, self._ready_schedule, self._period,
                       self._owns_inbox, self._tick_inputs, self._outputs, self.name, self._steps, self._releases)

    @property
    def done(self) -> bool:
        return self.next_tick >= self.n_ticks

    # -- receiving ------------------------------------------------------------------------------
    def offer(self, topic: str, msg: Any, raw: bytes | None = None) -> None:
        """Keep a received message. Raises ``Rejected`` for a duplicate of a kept one or a tick
        outside the run. Messages of ticks already stepped and no longer needed are dropped."""
        tick = msg.tick
        if tick >= self.n_ticks:
            raise Rejected(f"tick {tick} is beyond the run's last tick {self.n_ticks - 1}")
        self.fresh = True
        if tick < self.next_tick - self._keep:
            return                       # already stepped past it (e.g. a rate the core does not need)
        bucket = self._by_tick.get(tick)
        if bucket is None:
            bucket = self._by_tick[tick] = {}
        elif topic in bucket:
            raise Rejected(f"duplicate message on '{topic}' for tick {tick} (the first one is kept)")
        bucket[topic] = msg

    def _record_offer(self, topic: str, msg: Any, raw: bytes | None = None) -> None:
        """``offer`` of a recorder (bound in its place at construction): keep the message and its bytes."""
        tick = msg.tick
        if tick >= self.n_ticks:
            raise Rejected(f"tick {tick} is beyond the run's last tick {self.n_ticks - 1}")
        self.fresh = True
        if raw is None:
            raw = encode(msg)
        scheduled = topic in self._inputs
        if tick < self.next_tick:
            if scheduled:
                raise Rejected(f"late or duplicate message on '{topic}' for tick {tick} (already written)")
            tick = self.next_tick        # an event after its tick was written: record it with the next
        bucket = self._by_tick.get(tick)
        if bucket is None:
            bucket = self._by_tick[tick] = {}
        if scheduled:
            if topic in bucket:
                raise Rejected(f"duplicate message on '{topic}' for tick {tick} (the first one is kept)")
            bucket[topic] = msg
        records = self.records.get(tick)
        if records is None:
            records = self.records[tick] = []
        records.append((topic, type(msg), raw, msg.sim_time_s))

    def record_rejection(self, topic: str, reason: str) -> None:
        """A recorder keeps a trace of a message it refused (an ErrorReport at its next tick)."""
        k = min(self.next_tick, self.n_ticks - 1)
        rep = ErrorReport(run_id=self.core.run_id, tick=k, sim_time_s=k * self.tick_s, source=self.name,
                          topic=topic, reason=reason[:1000])
        self.records.setdefault(k, []).append((f"svc/{self.name}/error", ErrorReport, encode(rep), rep.sim_time_s))

    # -- stepping -------------------------------------------------------------------------------
    def missing(self, tick: int | None = None) -> list[str]:
        """Topics of the inputs still missing for ``tick`` (default: the next one)."""
        k = self.next_tick if tick is None else tick
        return [f"{t}" if lag == 0 else f"{t}@k-{lag}" for t, lag in self.required(k)
                if t not in self._by_tick.get(k - lag, {})]

    def required(self, tick: int) -> tuple[tuple[str, int], ...]:
        if tick < self._keep:
            return self.spec.required_at(tick)
        return self._schedule[(tick - self._keep) % self._period]

    def ready(self) -> bool:
        k = self.next_tick
        by = self._by_tick
        for topic, lag in self.required(k):
            bucket = by.get(k - lag)
            if bucket is None or topic not in bucket:
                return False
        return True

    def advance(self, until: int) -> list[Outbound]:
        """Run every tick below ``until`` whose inputs are in; return what the core published."""
        out: list[Outbound] = []
        limit = until if until < self.n_ticks else self.n_ticks
        self.fresh = False
        core, by_tick, keep, records_all, schedule, period, owns, inputs, outputs, name, steps, releases = self._fixed
        k = self.next_tick
        while k < limit:
            if not self.released:
                if releases:
                    released = core.release(k)
                    if released:
                        self._check(released, k)
                        out += released
                self.released = True
            # ready(): every input the declaration requires at tick k is in (inlined: per tick),
            # the inputs of one lag looked up in that tick's bucket
            for lag, topics in (schedule[(k - keep) % period] if k >= keep
                                else _by_lag([self.spec.required_at(k)])[0]):
                bucket = by_tick.get(k - lag)
                if bucket is None:
                    return out
                for topic in topics:
                    if topic not in bucket:
                        return out
            if steps:
                # one TickInputs per stepper, moved to tick k (a core uses it during step only)
                inputs.tick = k
                inputs._bucket = by_tick.get(k)
                if records_all:
                    inputs.records = self.records.pop(k, [])
                stepped = core.step(k, inputs)
                if stepped:
                    for topic, msg in stepped:           # _check, inlined (a step per tick)
                        if topic not in outputs or msg.tick != k or msg.source != name:
                            self._check(stepped, k)      # raises, naming what is wrong
                    out += stepped
            if owns:
                by_tick.pop(k - keep, None)
            k = self.next_tick = k + 1
            self.released = False
        return out

    def finish(self, status: str, reason: str = "") -> None:
        """End the core: a recorder first writes what it still holds (an aborted tick)."""
        if self.records_all and isinstance(self.core, RecorderCore):
            for k in sorted(self.records):
                self.core.write_records(self.records[k])
            self.records.clear()
        self.core.finish(status, reason)

    def _check(self, outs: list[Outbound], tick: int) -> None:
        """A core publishes only its declared outputs, stamped with its name and the tick."""
        outputs, name = self._outputs, self.name
        for topic, msg in outs:
            if topic not in outputs:
                raise RuntimeError(f"service {name!r} published {topic!r}, which it does not declare")
            if msg.tick != tick or msg.source != name:
                raise RuntimeError(f"service {name!r} published {topic!r} stamped tick {msg.tick} from "
                                   f"{msg.source!r} while at tick {tick}")


def _schedule(spec: ServiceSpec, first: int, period: int) -> list[tuple[tuple[str, int], ...]]:
    """``[spec.required_at(k) for k in range(first, first + period)]`` (ticks past every lag),
    built without the per-tick scan of every input: ticks where only the every-tick inputs are
    due share one tuple (a recorder's period is a day: 2,880 ticks, ~20 inputs)."""
    ins = [(i.topic, i.lag_ticks, i.rate.period_ticks, i.rate.offset_ticks) for i in spec.inputs]
    always = tuple((t, lag) for t, lag, p, _ in ins if p == 1)
    periodic = [(p, o) for _, _, p, o in ins if p > 1]
    out = []
    for k in range(first, first + period):
        if any(k % p == o for p, o in periodic):
            out.append(tuple((t, lag) for t, lag, p, o in ins if k % p == o))
        else:
            out.append(always)
    return out


def _by_lag(schedule: list[tuple[tuple[str, int], ...]]) -> list[tuple[tuple[int, tuple[str, ...]], ...]]:
    """Each tick's required (topic, lag) pairs as (lag, topics) groups, lags in first-seen
    order; ticks whose pairs are the same tuple share one grouped tuple."""
    grouped: dict[int, tuple[tuple[int, tuple[str, ...]], ...]] = {}
    out = []
    for required in schedule:
        g = grouped.get(id(required))
        if g is None:
            by: dict[int, list[str]] = {}
            for topic, lag in required:
                by.setdefault(lag, []).append(topic)
            g = grouped[id(required)] = tuple((lag, tuple(topics)) for lag, topics in by.items())
        out.append(g)
    return out
