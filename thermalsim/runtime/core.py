"""The service framework: pure service cores and the rules that make runs deterministic.

A service core never touches the bus. Per tick k the runtime calls

1. ``release(k)`` as soon as the coordinator releases tick k: outputs that need no tick-k
   input (weather, occupancy, the plant's state at t_k);
2. ``step(k)`` once every key in ``required(k)`` holds a message stamped tick k in the inbox:
   outputs that depend on tick-k inputs (SPOT, controller, the plant's integration).

A core may read only messages it has required (``inbox.get(key_suffix, tick)``); so what it
computes never depends on arrival order, and the same core gives the same outputs in one
process or many. See docs/causality.md.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Iterable

log = logging.getLogger(__name__)

Outbound = tuple[str, Any]      # (topic suffix, message object)


class InboxError(ValueError):
    pass


@dataclass
class Inbox:
    """Messages received by one service, keyed by (topic suffix, tick). First one wins."""

    _store: dict[tuple[str, int], Any] = field(default_factory=dict)

    def put(self, suffix: str, msg: Any) -> None:
        key = (suffix, int(msg.tick))
        if key in self._store:
            raise InboxError(f"duplicate message on '{suffix}' for tick {msg.tick}")
        self._store[key] = msg

    def has(self, suffix: str, tick: int) -> bool:
        return (suffix, tick) in self._store

    def get(self, suffix: str, tick: int) -> Any:
        try:
            return self._store[(suffix, tick)]
        except KeyError:
            raise KeyError(f"no message on '{suffix}' for tick {tick}") from None

    def missing(self, keys: Iterable[str], tick: int) -> list[str]:
        return [k for k in keys if (k, tick) not in self._store]

    def drop_before(self, tick: int) -> None:
        """Forget messages older than ``tick`` (bounded memory on long runs)."""
        for key in [k for k in self._store if k[1] < tick]:
            del self._store[key]


class ServiceCore:
    """Base class of every service core. Subclasses set ``name``, ``role`` and ``subscriptions``."""

    name: str = "service"
    role: str = "service"
    #: topic suffixes (wildcards allowed: '*' one segment, '**' the rest) this core receives
    subscriptions: tuple[str, ...] = ()
    #: how many ticks of history ``step`` may look back at (for Inbox pruning)
    history_ticks: int = 2

    def __init__(self) -> None:
        self.inbox = Inbox()

    def required(self, tick: int) -> list[str]:
        """Topic suffixes that must hold a tick-``tick`` message before ``step(tick)``."""
        return []

    def release(self, tick: int) -> list[Outbound]:
        return []

    def step(self, tick: int) -> list[Outbound]:
        return []

    def finish(self) -> None:
        """Called once after the last tick (or on abort)."""

    def accept(self, suffix: str, msg: Any) -> None:
        self.inbox.put(suffix, msg)

    def ready(self, tick: int) -> bool:
        return not self.inbox.missing(self.required(tick), tick)

    def after_tick(self, tick: int) -> None:
        self.inbox.drop_before(tick - self.history_ticks)


def suffix_matches(pattern: str, suffix: str) -> bool:
    """Zenoh-style matching of a key suffix: '*' = one segment, '**' = any number."""
    pp, ss = pattern.split("/"), suffix.split("/")

    def rec(i: int, j: int) -> bool:
        if i == len(pp):
            return j == len(ss)
        if pp[i] == "**":
            return any(rec(i + 1, jj) for jj in range(j, len(ss) + 1))
        if j == len(ss):
            return False
        return (pp[i] == "*" or pp[i] == ss[j]) and rec(i + 1, j + 1)

    return rec(0, 0)
