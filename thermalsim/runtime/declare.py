"""Service declarations: what a service reads, what it publishes, when (mosaik's ``meta`` and
``connect`` in one place).

A service states, in its ``declare`` class method, a ``ServiceSpec``: its inputs (topic,
message type, the ticks at which it needs them, and whether it needs the message of the same
tick or of an earlier one), its outputs (topic, message type, rate, and whether the output is
computed before or after the service reads its tick-k inputs) and its rate. Everything the
runtime does with a service is derived from this declaration and nothing else:

* the Zenoh subscriptions of its process;
* its readiness rule (``ServiceSpec.required_at``): step(k) runs once every input it needs at
  tick k is in;
* what a recorder (the logger) expects for each tick (the scheduled recorded outputs of all
  services), so no service has to announce what it published;
* the connection-graph check at start-up (``thermalsim.runtime.graph``): every input has
  exactly one producer of the same type whose rate covers it, and every same-tick cycle is
  broken by a release-phase output or a lagged input;
* the owner of each topic (receivers reject a message from anyone else) and an access table
  (who may publish and subscribe which key expressions) for an access-control configuration;
* the causality table in docs/causality.md (tests/test_declarations.py checks it).

Time: integer ticks of 30 s. A rate ``Every(p, o)`` means the ticks k with k mod p = o.
An output of phase ``"release"`` at tick k is computed from the service's state alone (it
depends only on inputs of ticks < k): the plant's state at t_k is one. An input with
``lag_ticks = 1`` is the message of tick k - 1 (mosaik's time-shifted connection); at tick 0
it does not exist and is not required.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from thermalsim.protocols import messages as m

Phase = Literal["release", "step"]
#: a message dataclass of thermalsim.protocols (has SCHEMA_NAME, SCHEMA_VERSION)
MessageClass = type[Any]


@dataclass(frozen=True)
class Every:
    """The ticks k with k mod ``period_ticks`` = ``offset_ticks`` (30-s ticks)."""

    period_ticks: int = 1
    offset_ticks: int = 0

    def __post_init__(self) -> None:
        if self.period_ticks < 1 or not 0 <= self.offset_ticks < self.period_ticks:
            raise ValueError(f"invalid rate: every {self.period_ticks} ticks at offset {self.offset_ticks}")

    def at(self, tick: int) -> bool:
        return tick % self.period_ticks == self.offset_ticks

    def describe(self, tick_s: int = 30) -> str:
        if self.period_ticks == 1:
            return f"every tick ({tick_s} s)"
        seconds = self.period_ticks * tick_s
        span = f"{seconds // 86400} d" if seconds % 86400 == 0 else (
            f"{seconds // 3600} h" if seconds % 3600 == 0 else f"{seconds // 60} min")
        at = "" if self.offset_ticks == 0 else f", offset {self.offset_ticks} ticks"
        return f"every {span}{at}"


EVERY_TICK = Every()


@dataclass(frozen=True)
class Input:
    """A message a service needs: at its ticks ``rate``, the message of tick k - ``lag_ticks``."""

    topic: str                       # topic suffix under thermalsim/<run_id>/, e.g. "plant/rooms"
    message: MessageClass
    rate: Every = EVERY_TICK
    lag_ticks: int = 0               # 0: same tick; 1: previous tick (an explicit cycle break)
    description: str = ""

    def __post_init__(self) -> None:
        if self.lag_ticks < 0:
            raise ValueError(f"input {self.topic}: lag_ticks must be >= 0")


@dataclass(frozen=True)
class Output:
    """A topic a service owns. ``rate`` None marks an event topic (errors, diagnostics): not
    scheduled, so no one may require it. ``recorded`` False marks the control plane."""

    topic: str
    message: MessageClass
    rate: Every | None = EVERY_TICK
    phase: Phase = "step"
    recorded: bool = True
    description: str = ""


@dataclass(frozen=True)
class ServiceSpec:
    """One service of a run: its name, role, inputs, outputs and rate.

    ``records_all``: the service receives every recorded message of the run with its bytes (a
    recorder: the logger); its inputs are then every scheduled recorded output of the others
    (filled in by ``thermalsim.runtime.graph.resolve``).
    """

    name: str
    role: str
    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()
    rate: Every = EVERY_TICK
    records_all: bool = False
    description: str = ""
    #: a step may take long (seconds: an MPC solve), so its process steps in its main thread
    #: rather than in the bus's receive thread (which must keep serving the session)
    long_steps: bool = False
    #: the longest one step may take [s] (wall clock): the progress deadline allows for it, so
    #: a long solve is never taken for a stall (thermalsim.runtime.progress)
    longest_step_s: float = 0.0
    _cache: dict[int, tuple[tuple[str, int], ...]] = field(default_factory=dict, compare=False, repr=False, hash=False)

    def __post_init__(self) -> None:
        if not self.name or any(c in self.name for c in "/*$?# "):
            raise ValueError(f"invalid service name {self.name!r}")
        seen: set[str] = set()
        for inp in self.inputs:
            key = f"{inp.topic}@{inp.lag_ticks}"
            if key in seen:
                raise ValueError(f"service {self.name}: input {inp.topic} (lag {inp.lag_ticks}) declared twice")
            seen.add(key)
        tops = [o.topic for o in self.outputs]
        if len(tops) != len(set(tops)):
            raise ValueError(f"service {self.name}: an output topic is declared twice")
        if not self.longest_step_s >= 0.0:
            raise ValueError(f"service {self.name}: longest_step_s must be >= 0, got {self.longest_step_s}")

    @property
    def max_lag_ticks(self) -> int:
        return max((i.lag_ticks for i in self.inputs), default=0)

    @property
    def is_source(self) -> bool:
        """A service with no inputs: only the coordinator's grant paces it."""
        return not self.inputs

    @property
    def period_ticks(self) -> int:
        """Length of the input schedule (lcm of every input's period)."""
        p = 1
        for i in self.inputs:
            p = math.lcm(p, i.rate.period_ticks)
        return p

    def required_at(self, tick: int) -> tuple[tuple[str, int], ...]:
        """(topic, lag) of every input that must be in before ``step(tick)``: the message on
        ``topic`` stamped tick - lag (derived from the declaration, cached)."""
        key = tick % self.period_ticks if tick >= self.max_lag_ticks else -1 - tick
        got = self._cache.get(key)
        if got is None:
            got = tuple((i.topic, i.lag_ticks) for i in self.inputs
                        if i.rate.at(tick) and tick - i.lag_ticks >= 0)
            self._cache[key] = got
        return got

    def output(self, topic: str) -> Output | None:
        for o in self.outputs:
            if o.topic == topic:
                return o
        return None

    def subscriptions(self) -> tuple[str, ...]:
        """Topic suffixes this service's process subscribes to ('**' for a recorder)."""
        if self.records_all:
            return ("**",)
        return tuple(sorted({i.topic for i in self.inputs}))

    def with_inputs(self, inputs: tuple[Input, ...]) -> "ServiceSpec":
        return replace(self, inputs=inputs, _cache={})


def standard_outputs(name: str) -> tuple[Output, ...]:
    """Outputs every service owns besides its data: errors, diagnostics, start-up, progress."""
    return (
        Output(f"svc/{name}/error", m.ErrorReport, rate=None,
               description="a rejected message or a recovered fault"),
        Output(f"diag/{name}", m.Diagnostics, rate=None,
               description="machine-dependent timings (skipped by identity checks)"),
        Output(f"svc/{name}/ready", m.ServiceReady, rate=None, recorded=False, description="start-up handshake"),
        Output(f"svc/{name}/progress", m.Progress, rate=None, recorded=False,
               description="last completed tick (flow control, stall diagnosis)"),
    )


def service_spec(name: str, role: str, *, inputs: tuple[Input, ...] = (), outputs: tuple[Output, ...] = (),
                 records_all: bool = False, description: str = "", long_steps: bool = False,
                 longest_step_s: float = 0.0) -> ServiceSpec:
    """A ServiceSpec with the standard outputs added (what every ``declare`` returns)."""
    return ServiceSpec(name=name, role=role, inputs=inputs, outputs=outputs + standard_outputs(name),
                       records_all=records_all, description=description, long_steps=long_steps,
                       longest_step_s=longest_step_s)


#: how far (ticks) any service may run ahead of the slowest one: the coordinator's grant is at
#: most this far beyond the slowest service's last finished tick, so no genuine message of a
#: run carries a tick more than this beyond any receiver's next tick
RUN_AHEAD_TICKS = 60

#: the coordinator's outputs (it is part of the runtime, not a row of the services table)
COORDINATOR = "coordinator"
COORDINATOR_OUTPUTS: tuple[Output, ...] = (
    Output("clock/grant", m.Grant, rate=None, recorded=False,
           description="ticks below until_tick may be computed (the run-ahead window)"),
    Output("clock/control", m.RunControl, rate=None, recorded=False, description="start / stop / abort"),
    Output("clock/pacing", m.PacingReport, rate=None, recorded=True,
           description="wall-clock pacing: late ticks so far (machine-dependent; wall-clock runs only)"),
)
