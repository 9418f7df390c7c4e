"""Progress deadline: which service has stopped making progress while its peers wait for it.

Pure: the caller (the coordinator, phase B) reports each service's finished ticks and its own
clock; ``check(now)`` names every service that has had all its inputs for longer than its
deadline without finishing its next tick. Services that are merely waiting (for a wedged
peer, transitively) are listed as waiting, never blamed - so a SIGSTOPped process is named,
not the first of its peers to give up.

Readiness comes from the declarations: ``needs[s]`` lists the upstream services whose tick
``k - lag`` service ``s`` needs for its tick ``k``. A service's deadline is a grace period plus
its longest declared step (the MPC's longest decision), so a long solve is never a stall.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence


@dataclass(frozen=True)
class Dependency:
    """Tick k of a service needs the upstream's tick k - ``lag`` finished, at the ticks k with
    k mod ``every`` = ``offset`` (an input needed every 10 min, say)."""

    upstream: str
    lag: int = 0                     # tick k needs the upstream's tick k - lag
    every: int = 1
    offset: int = 0

    def applies(self, tick: int) -> bool:
        return self.every == 1 or tick % self.every == self.offset


@dataclass(frozen=True)
class Stall:
    """Services past their deadline, how long each has been ready, and who waits on them."""

    wedged: tuple[str, ...]
    ready_for_s: Mapping[str, float]
    next_tick: Mapping[str, int]
    waiting: tuple[str, ...]

    def message(self) -> str:
        parts = [f"{s} has had every input for tick {self.next_tick[s]} for {self.ready_for_s[s]:.1f} s "
                 f"without finishing it" for s in self.wedged]
        if self.waiting:
            parts.append(f"waiting on it: {', '.join(self.waiting)}")
        return "; ".join(parts)


def deadlines(services: Sequence[str], longest_step_s: Mapping[str, float], grace_s: float = 10.0) -> dict[str, float]:
    """Each service's deadline: ``grace_s`` plus its longest declared step."""
    unknown = set(longest_step_s) - set(services)
    if unknown:
        raise ValueError(f"longest steps declared for unknown services {sorted(unknown)}")
    return {s: grace_s + float(longest_step_s.get(s, 0.0)) for s in services}


@dataclass
class ProgressWatch:
    """``done[s]`` is the last tick service ``s`` finished (-1: none yet); ticks 0..n_ticks-1."""

    needs: Mapping[str, Sequence[Dependency]]
    deadline_s: Mapping[str, float]
    n_ticks: int
    start_s: float
    max_ahead: int | None = None     # a service may not start tick > slowest done + max_ahead
    done: dict[str, int] = field(default_factory=dict)
    _ready_since: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = set(self.needs)
        for s, deps in self.needs.items():
            for d in deps:
                if d.upstream not in names:
                    raise ValueError(f"{s} needs {d.upstream!r}, which is not a service of the run")
        missing = names - set(self.deadline_s)
        if missing:
            raise ValueError(f"no deadline for {sorted(missing)}")
        self.done = {s: -1 for s in self.needs}
        self._refresh(self.start_s)

    def finished(self, service: str, tick: int, now: float) -> None:
        """``service`` has finished ``tick`` (and every tick before it)."""
        if service not in self.done:
            raise KeyError(f"unknown service {service!r}")
        if tick > self.done[service]:
            self.done[service] = tick
            self._ready_since.pop(service, None)      # its next tick starts now
        self._refresh(now)

    def ready(self, service: str) -> bool:
        nxt = self.done[service] + 1
        if nxt >= self.n_ticks:
            return False
        if self.max_ahead is not None and nxt > min(self.done.values()) + 1 + self.max_ahead:
            return False
        return all(self.done[d.upstream] >= nxt - d.lag for d in self.needs[service] if d.applies(nxt))

    def check(self, now: float) -> Stall | None:
        wedged = tuple(sorted(s for s, t in self._ready_since.items() if now - t > self.deadline_s[s]))
        if not wedged:
            return None
        waiting = tuple(sorted(s for s in self.done if s not in wedged and self._waits_on(s, set(wedged))))
        return Stall(wedged, {s: now - self._ready_since[s] for s in wedged},
                     {s: self.done[s] + 1 for s in wedged}, waiting)

    def complete(self) -> bool:
        return all(t >= self.n_ticks - 1 for t in self.done.values())

    def _refresh(self, now: float) -> None:
        for s in self.done:
            if self.ready(s):
                self._ready_since.setdefault(s, now)
            else:
                self._ready_since.pop(s, None)

    def _waits_on(self, service: str, wedged: set[str]) -> bool:
        """True if ``service``'s next tick is blocked, directly or through others, by ``wedged``."""
        seen: set[str] = set()
        stack = [service]
        while stack:
            s = stack.pop()
            if s in seen:
                continue
            seen.add(s)
            nxt = self.done[s] + 1
            for d in self.needs[s]:
                if d.applies(nxt) and self.done[d.upstream] < nxt - d.lag:
                    if d.upstream in wedged:
                        return True
                    stack.append(d.upstream)
        return False
