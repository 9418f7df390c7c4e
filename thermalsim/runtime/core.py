"""The service framework: pure service cores behind a declaration.

A service core never touches the bus. It declares what it reads and publishes
(``declare``, see thermalsim.runtime.declare) and, per tick k, the runtime calls

1. ``release(k)``: outputs computed from the core's own state, before any tick-k input
   (the plant's state at t_k); a core sees no input here, so a release output cannot depend
   on the same tick;
2. ``step(k, inputs)`` once every input the declaration requires at tick k is in:
   ``inputs.get(topic)`` returns the tick-k message, ``inputs.get(topic, lag=1)`` the
   tick-(k-1) one; asking for anything undeclared is an error. ``inputs`` is valid during the
   call only (the runtime reuses the object for the next step): keep the messages, not it.

What a core computes therefore never depends on arrival order, and the same core gives the
same outputs in one process or many (docs/causality.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Mapping, TypeVar

if TYPE_CHECKING:
    from thermalsim.runtime.declare import ServiceSpec
    from thermalsim.scenario import Scenario

Outbound = tuple[str, Any]      # (topic suffix, message object)
TICK_S = 30                     # the base tick [s] (thermalsim.scenario.TICK_S; no import cycle here)
C = TypeVar("C", bound="ServiceCore")


class InputError(KeyError):
    """A core asked for an input it did not declare, or one that is not in for this tick."""


@dataclass(frozen=True)
class ServiceContext:
    """What a service is built from: the scenario, the run, and its row of the services table."""

    scenario: "Scenario"
    run_id: str
    name: str                        # the service's name in this run, e.g. "spot-room1"
    room: str | None = None          # the room of a per-room row (``for_each = "room"``)
    out_path: Path | None = None     # where a recorder writes
    options: Mapping[str, Any] | None = None   # the row's ``options`` table
    services: tuple[str, ...] = ()   # every service of the run (the services table, expanded)


class TickInputs:
    """The inputs of one step: the declared messages of tick k (or k - lag), nothing else.
    A recorder also finds every message of the tick, with its bytes, in ``records``."""

    __slots__ = ("tick", "_by_tick", "_allowed", "records", "_now", "_bucket")

    def __init__(self, tick: int, by_tick: Mapping[int, Mapping[str, Any]], allowed: frozenset[tuple[str, int]],
                 records: list[tuple[str, type, bytes, int]] | None = None, now: frozenset[str] | None = None):
        """``now``: the topics of ``allowed`` with lag 0 (derived when not given)."""
        self.tick = tick
        self._by_tick = by_tick
        self._allowed = allowed
        self.records = records if records is not None else []
        self._now = now if now is not None else frozenset(t for t, lag in allowed if lag == 0)
        self._bucket = by_tick.get(tick)

    def get(self, topic: str, lag: int = 0) -> Any:
        if lag == 0 and topic in self._now:     # the common case, without the error paths
            bucket = self._bucket
            if bucket is not None:
                msg = bucket.get(topic)
                if msg is not None:
                    return msg
        if (topic, lag) not in self._allowed:
            raise InputError(f"input {topic!r} (lag {lag}) is not declared")
        try:
            return self._by_tick[self.tick - lag][topic]
        except KeyError:
            raise InputError(f"no message on {topic!r} for tick {self.tick - lag}") from None

    def get_each(self, topics: tuple[str, ...]) -> list[Any]:
        """``[self.get(t) for t in topics]`` (lag 0): one call for several same-tick inputs."""
        bucket = self._bucket
        if bucket is not None and self._now.issuperset(topics):
            try:
                return list(map(bucket.__getitem__, topics))
            except KeyError:
                pass                             # get names what is missing
        return [self.get(t) for t in topics]

    def has(self, topic: str, lag: int = 0) -> bool:
        if (topic, lag) not in self._allowed:
            return False
        bucket = self._by_tick.get(self.tick - lag)
        return bucket is not None and topic in bucket


class ServiceCore:
    """Base class of every service core (see the module docstring).

    Subclasses implement ``declare`` (a class method: the coordinator and the launcher build
    every declaration without building any core) and ``release`` / ``step``.
    """

    #: whether ``step`` receives the raw bytes of every message (a recorder)
    wants_bytes: ClassVar[bool] = False

    def __init__(self, ctx: ServiceContext, spec: "ServiceSpec"):
        self.ctx = ctx
        self.spec = spec
        self.name = ctx.name
        self.run_id = ctx.run_id

    @classmethod
    def declare(cls, ctx: ServiceContext) -> "ServiceSpec":  # pragma: no cover - interface
        raise NotImplementedError

    @classmethod
    def for_scenario(cls: type[C], scenario: "Scenario", run_id: str, name: str | None = None, *,
                     room: str | None = None, out_path: Path | None = None) -> C:
        """A core outside any run (tests, tools): its context and declaration from the scenario."""
        ctx = ServiceContext(scenario=scenario, run_id=run_id, name=name or cls.__name__.removesuffix("Core").lower(),
                             room=room, out_path=out_path)
        return cls(ctx, cls.declare(ctx))

    def release(self, tick: int) -> list[Outbound]:
        return []

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        return []

    def finish(self, status: str, reason: str = "") -> None:
        """Called once after the last tick, or on abort / interrupt (``status``)."""

    def header(self, tick: int) -> dict[str, Any]:
        """The message header of this service at ``tick`` (run id, tick, simulated time, source)."""
        return {"run_id": self.run_id, "tick": tick, "sim_time_s": tick * TICK_S, "source": self.name}


class RecorderCore(ServiceCore):
    """A core that records the run (``records_all`` in its declaration): ``step(k, inputs)``
    finds every message of tick k, with its bytes, in ``inputs.records``."""

    wants_bytes = True
    #: where the recording ended up (set by ``finish``)
    result_path: Path | None = None

    def write_records(self, records: list[tuple[str, type, bytes, int]]) -> None:  # pragma: no cover
        """Write records left over when the run ends early (called before ``finish``)."""
        raise NotImplementedError
