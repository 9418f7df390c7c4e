"""The connection graph of a run, derived from the services' declarations, checked at start-up.

``resolve(specs)`` fills in the recorder's inputs and checks that

1. every output topic has exactly one owner;
2. every input has exactly one producer, of the declared message type, with an output rate
   that covers every tick the input is needed at (after its lag) - an event topic (errors,
   diagnostics) can never be required;
3. no same-tick cycle is left unbroken: the nodes are (service, phase), with an edge from the
   phase that produces an output to the ``step`` of each service that needs it in the same
   tick, and from a service's ``release`` to its ``step``. The plant's state at t_k is a
   release output (it depends on tick k - 1 only), which is what breaks the
   plant -> SPOT -> plant loop; a lagged input breaks a loop the same way.

A violation raises ``GraphError`` naming the services and the topic. The resolved ``RunGraph``
also answers who owns a topic, who reads it, what each service may publish and subscribe
(``access_suffixes``: the router's access control is generated from it), which upstream ticks
each service needs (``progress_needs``: the progress deadline), which service to blame when a
run stalls, and the causality table of docs/causality.md.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Iterable, Mapping

from thermalsim.runtime.declare import COORDINATOR, COORDINATOR_OUTPUTS, Every, Input, Output, ServiceSpec
from thermalsim.runtime.progress import Dependency


class GraphError(ValueError):
    """The declared services do not form a valid run (the message names services and topics)."""


def _covers(producer: Every, consumer: Every, lag: int) -> int | None:
    """First consumer tick (>= lag) at which the producer's rate has no message, or None."""
    period = math.lcm(producer.period_ticks, consumer.period_ticks)
    start = consumer.offset_ticks
    while start < lag:
        start += consumer.period_ticks
    for k in range(start, start + period + 1, consumer.period_ticks):
        if not producer.at(k - lag):
            return k
    return None


@dataclass(frozen=True)
class RunGraph:
    """The resolved services of a run (recorder inputs filled in) and their connections."""

    specs: tuple[ServiceSpec, ...]
    owners: Mapping[str, str]                   # topic -> owning service
    outputs: Mapping[str, Output]               # topic -> its declaration

    def spec(self, name: str) -> ServiceSpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise KeyError(f"no service {name!r} in this run; services: {[s.name for s in self.specs]}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs)

    def owner_of(self, topic: str) -> str | None:
        return self.owners.get(topic)

    def readers_of(self, topic: str) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs if s.records_all and self.outputs[topic].recorded
                     or any(i.topic == topic for i in s.inputs))

    def recorded_topics(self) -> tuple[str, ...]:
        return tuple(sorted(t for t, o in self.outputs.items() if o.recorded))

    def digest(self) -> str:
        """A short fingerprint of the declarations (every process must build the same graph)."""
        parts = []
        for s in self.specs:
            parts.append(f"{s.name}|{s.role}|{s.records_all}")
            parts += [f" in {i.topic} {i.message.__name__} {i.rate} {i.lag_ticks}" for i in s.inputs]
            parts += [f" out {o.topic} {o.message.__name__} {o.rate} {o.phase} {o.recorded}" for o in s.outputs]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]

    # -- access control (what an authenticated service may do) --------------------------------
    def access_suffixes(self) -> dict[str, dict[str, tuple[str, ...]]]:
        """Per service (and the coordinator): the run-relative key expressions it may publish
        (its outputs) and subscribe to (its inputs, or ``**`` for a recorder, and the clock).
        The coordinator reads every service's start-up, progress and error topics."""
        clock = tuple(o.topic for o in COORDINATOR_OUTPUTS)
        table: dict[str, dict[str, tuple[str, ...]]] = {}
        for s in self.specs:
            table[s.name] = {"publish": tuple(o.topic for o in s.outputs),
                             "subscribe": tuple(sorted(set(s.subscriptions() + clock)))}
        table[COORDINATOR] = {
            "publish": clock,
            "subscribe": tuple(f"svc/{s.name}/{kind}" for s in self.specs for kind in ("ready", "progress", "error")),
        }
        return table

    def access_table(self, root: str) -> dict[str, dict[str, tuple[str, ...]]]:
        """``access_suffixes`` as full Zenoh key expressions under ``root`` (``thermalsim/<run_id>``)."""
        return {name: {what: tuple(f"{root}/{k}" for k in keys) for what, keys in grant.items()}
                for name, grant in self.access_suffixes().items()}

    # -- progress (which upstream ticks each service's next tick needs) -------------------------
    def progress_needs(self) -> dict[str, tuple[Dependency, ...]]:
        """Per service: the upstream ticks its tick k needs finished. An input on topic t (lag
        l) owned by o needs o's tick k - l if t is a step output, and o's tick k - l - 1 if t is
        a release output (released right after o's step of the tick before)."""
        out: dict[str, tuple[Dependency, ...]] = {}
        for s in self.specs:
            deps = set()
            for i in s.inputs:
                owner = self.owners[i.topic]
                extra = 1 if self.outputs[i.topic].phase == "release" else 0
                deps.add(Dependency(owner, i.lag_ticks + extra, i.rate.period_ticks, i.rate.offset_ticks))
            out[s.name] = tuple(sorted(deps, key=lambda d: (d.upstream, d.lag, d.every, d.offset)))
        return out

    # -- stalls ---------------------------------------------------------------------------------
    def blame(self, waiting: Mapping[str, Iterable[str]]) -> str | None:
        """The service a stalled run waits on: follow "S waits for topic t" to t's owner until a
        service that waits for nothing (it is busy, wedged or gone). ``waiting`` maps each
        blocked service to the topics it is missing. None if the chain loops (a deadlock)."""
        if not waiting:
            return None
        start = min(waiting, key=lambda n: self.names.index(n) if n in self.names else len(self.names))
        seen: list[str] = []
        current = start
        while current in waiting and list(waiting[current]):
            if current in seen:
                return None
            seen.append(current)
            topic = sorted(waiting[current])[0]
            nxt = self.owner_of(topic)
            if nxt is None:
                return current
            current = nxt
        return current

    # -- documentation --------------------------------------------------------------------------
    def causality_rows(self, tick_s: int = 30) -> list[tuple[str, str, str, str, str, str]]:
        """(topic, message, publisher, rate, phase, readers) per output, sorted by topic."""
        rows: list[tuple[str, str, str, str, str, str]] = []
        for topic in sorted(self.outputs):
            o = self.outputs[topic]
            readers = []
            for s in self.specs:
                for i in s.inputs:
                    if i.topic == topic and not s.records_all:
                        lag = "" if i.lag_ticks == 0 else f", tick k-{i.lag_ticks}"
                        when = "" if i.rate.period_ticks == 1 else f" ({i.rate.describe(tick_s)}{lag})"
                        readers.append(f"{s.name}{when if when else (f' ({lag[2:]})' if lag else '')}")
                if s.records_all and o.recorded:
                    readers.append(f"{s.name} (records)")
            rate = "events" if o.rate is None else o.rate.describe(tick_s)
            rows.append((topic, str(o.message.SCHEMA_NAME), self.owners[topic], rate, o.phase if o.rate else "-",
                         ", ".join(readers) or "-"))
        return rows

    def causality_markdown(self, tick_s: int = 30) -> str:
        lines = ["| topic | message | publisher | rate | phase | read by |", "|---|---|---|---|---|---|"]
        for row in self.causality_rows(tick_s):
            lines.append("| " + " | ".join(f"`{row[0]}`" if i == 0 else row[i] for i in range(6)) + " |")
        return "\n".join(lines)


def _recorder_inputs(specs: list[ServiceSpec], recorder: ServiceSpec) -> tuple[Input, ...]:
    """A recorder needs, at each tick, every scheduled recorded output of the other services."""
    out = []
    for s in specs:
        if s is recorder:
            continue
        for o in s.outputs:
            if o.recorded and o.rate is not None:
                out.append(Input(o.topic, o.message, rate=o.rate, lag_ticks=0,
                                 description=f"recorded output of {s.name}"))
    return tuple(sorted(out, key=lambda i: i.topic))


def resolve(specs: Iterable[ServiceSpec]) -> RunGraph:
    """Check the declarations and return the run's graph (see the module docstring)."""
    specs = list(specs)
    names = [s.name for s in specs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise GraphError(f"service name(s) {dup} appear more than once in the services table")
    if COORDINATOR in names:
        raise GraphError(f"'{COORDINATOR}' is the runtime's clock; no service may take its name")
    specs = [s.with_inputs(_recorder_inputs(specs, s)) if s.records_all else s for s in specs]

    owners: dict[str, str] = {}
    outputs: dict[str, Output] = {}
    for s in specs:
        for o in s.outputs:
            if o.topic in owners:
                raise GraphError(f"topic {o.topic!r} is declared as an output by both {owners[o.topic]!r} "
                                 f"and {s.name!r}; a topic has exactly one owner")
            owners[o.topic] = s.name
            outputs[o.topic] = o
    for o in COORDINATOR_OUTPUTS:
        if o.topic in owners:
            raise GraphError(f"topic {o.topic!r} belongs to the coordinator, not to {owners[o.topic]!r}")
    for o in COORDINATOR_OUTPUTS:
        if o.recorded:                   # the coordinator's recorded events (pacing): receivers check the owner
            owners[o.topic] = COORDINATOR
            outputs[o.topic] = o

    for s in specs:
        for i in s.inputs:
            owner = owners.get(i.topic)
            if owner is None:
                raise GraphError(f"service {s.name!r} needs {i.topic!r} ({i.message.SCHEMA_NAME}) but no service "
                                 f"of this run publishes it")
            if owner == s.name and i.lag_ticks == 0:
                raise GraphError(f"service {s.name!r} needs its own output {i.topic!r} in the same tick")
            o = outputs[i.topic]
            if o.message is not i.message:
                raise GraphError(f"{s.name!r} expects {i.message.SCHEMA_NAME} on {i.topic!r} but {owner!r} "
                                 f"publishes {o.message.SCHEMA_NAME}")
            if o.rate is None:
                raise GraphError(f"{s.name!r} requires {i.topic!r}, an event topic of {owner!r} (never scheduled)")
            gap = _covers(o.rate, i.rate, i.lag_ticks)
            if gap is not None:
                raise GraphError(f"{s.name!r} needs {i.topic!r} at tick {gap} (message of tick {gap - i.lag_ticks}) "
                                 f"but {owner!r} publishes it {o.rate.describe()}")

    # same-tick dependencies between (service, phase) nodes must form a DAG
    edges: dict[tuple[str, str], set[tuple[str, str]]] = {}
    for s in specs:
        edges.setdefault((s.name, "release"), set()).add((s.name, "step"))
        edges.setdefault((s.name, "step"), set())
        for i in s.inputs:
            if i.lag_ticks == 0:
                edges.setdefault((owners[i.topic], outputs[i.topic].phase), set()).add((s.name, "step"))
    state: dict[tuple[str, str], int] = {}
    path: list[tuple[str, str]] = []

    def visit(node: tuple[str, str]) -> None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                raise GraphError("unbroken same-tick cycle: " + " -> ".join(f"{n}.{p}" for n, p in cycle)
                                 + " (declare one output phase='release' or one input lag_ticks=1)")
            if state.get(nxt) is None:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(edges):
        if state.get(node) is None:
            visit(node)
    return RunGraph(specs=tuple(specs), owners=owners, outputs=outputs)
