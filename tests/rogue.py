"""A rogue Zenoh client for a run's router, and the attacks of issue 10's table.

``RogueClient`` opens a client session on a run's router with no credentials, wrong ones, or
credentials stolen from a service (``open_rogue`` raises ``Refused`` when the router will not
have it). ``ATTACKS`` builds each row of the table as (topic suffix, payload) pairs for a run
(its id, rooms and ticks); ``send`` puts them. A passive subscriber is ``rogue.listen("**")``.

Phase A uses it against a secured router (tests/test_security.py); phase B points it at a
whole run and checks the run completes with the clean run's data stream and KPIs.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import msgpack

from thermalsim.protocols import AhuCommand, OccupancyDayPlan, RoomStates, RunControl, WeatherActual, encode
from thermalsim.runtime.security import Credential, client_config, read_credential, to_zenoh

TICK_S = 30
DECISION_TICKS = 20          # the controller decides every 10 min


class Refused(Exception):
    """The router refused the session (no or wrong credentials, untrusted certificate)."""


@dataclass
class Collector:
    """Samples received on a subscription: (key, payload) in arrival order."""

    samples: list[tuple[str, bytes]] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __call__(self, sample: Any) -> None:
        with self._lock:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))

    def keys(self) -> list[str]:
        with self._lock:
            return [k for k, _ in self.samples]

    def wait_for(self, predicate: Callable[[list[tuple[str, bytes]]], bool], timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if predicate(self.samples):
                    return True
            time.sleep(0.01)
        return False


class RogueClient:
    """A client session on a run's router; ``root`` is ``thermalsim/<run_id>``."""

    def __init__(self, session: Any, root: str):
        self.session = session
        self.root = root
        self._subs: list[Any] = []

    def put(self, suffix: str, payload: bytes, *, block: bool = False) -> None:
        """``block``: CongestionControl.BLOCK (no message dropped on the way, for tests that
        count arrivals); by default Zenoh's DROP, as any client would send."""
        if block:
            import zenoh
            self.session.put(f"{self.root}/{suffix}", payload, congestion_control=zenoh.CongestionControl.BLOCK)
        else:
            self.session.put(f"{self.root}/{suffix}", payload)

    def listen(self, suffix: str) -> Collector:
        c = Collector()
        self._subs.append(self.session.declare_subscriber(f"{self.root}/{suffix}", c))
        return c

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.session.close()


def open_rogue(endpoint: str, root: str, credential: Credential | None = None, *,
               ca_certificate: str | Path | None = None) -> RogueClient:
    import zenoh
    if endpoint.startswith("tls/") and ca_certificate is None:
        # client_config refuses this; a rogue tries anyway (the system's web roots are used)
        conf = client_config("tcp/" + endpoint[4:], credential)
        conf["connect"] = {"endpoints": [endpoint]}
    else:
        conf = client_config(endpoint, credential, ca_certificate=ca_certificate)
    try:
        session = zenoh.open(to_zenoh(conf))
    except zenoh.ZError as exc:
        raise Refused(str(exc).splitlines()[0]) from None
    return RogueClient(session, root)


def stolen_credential(out_dir: Path, run_id: str, service: str, timeout_s: float = 60.0) -> Credential:
    """A service's credential read from the run's secrets folder, as any process of the same
    user can (the threat model's stated limit, docs/security.md)."""
    path = Path(out_dir) / f"{run_id}.secrets" / f"{service}.json"
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} never appeared")
        time.sleep(0.02)
    time.sleep(0.05)                # written whole (0600, fsync) but give the writer a moment
    return read_credential(path)


def ca_of(out_dir: Path, run_id: str) -> Path | None:
    ca = Path(out_dir) / f"{run_id}.secrets" / "tls" / "ca.pem"
    return ca if ca.exists() else None


# -- the attacks ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class RunFacts:
    """What a rogue needs to know of a run to forge plausible messages."""

    run_id: str
    room_ids: tuple[str, ...]
    n_ticks: int


Attack = Callable[[RunFacts], Iterator[tuple[str, bytes]]]


def _hdr(facts: RunFacts, tick: int, source: str) -> dict[str, Any]:
    return dict(run_id=facts.run_id, tick=tick, sim_time_s=tick * TICK_S, source=source)


def forged_control(facts: RunFacts) -> Iterator[tuple[str, bytes]]:
    """A well-formed control/ahu (source "controller") for every future decision tick: full
    heating at maximum flow."""
    n = len(facts.room_ids)
    for tick in range(0, facts.n_ticks, DECISION_TICKS):
        yield "control/ahu", encode(AhuCommand(
            **_hdr(facts, tick, "controller"), controller="schedule", supply_temp_c=35.0, recirc_fraction=0.8,
            room_ids=facts.room_ids, room_flow_m3_s=(0.8,) * n, valid_ticks=DECISION_TICKS, status="ok",
            comfort_slack_k=0.0, planned_heater_duty=(), planned_fan_effect_pmv=(), note="forged"))


def cold_rooms(facts: RunFacts, hours: tuple[int, int] = (9, 18)) -> Iterator[tuple[str, bytes]]:
    """plant/rooms at 15 degC for every tick of occupied hours (09:00-18:00)."""
    n = len(facts.room_ids)
    for tick in range(facts.n_ticks):
        if hours[0] * 3600 <= (tick * TICK_S) % 86400 < hours[1] * 3600:
            yield "plant/rooms", encode(RoomStates(
                **_hdr(facts, tick, "plant"), room_ids=facts.room_ids, t_oc_c=(15.0,) * n, t_un_c=(15.0,) * n,
                t_return_c=15.0))


def mixed_keys(facts: RunFacts) -> Iterator[tuple[str, bytes]]:
    """One ~200-byte map with both str and bytes extra keys (crashed sorted() in decode)."""
    body: dict[Any, Any] = {"schema": "thermalsim.WeatherActual", "schema_version": 1, **_hdr(facts, 1, "weather"),
                            "t_out_c": -5.0, "extra": 1, b"extra": 2}
    yield "weather/actual", msgpack.packb(body, use_bin_type=True)


def deep_nesting(facts: RunFacts) -> Iterator[tuple[str, bytes]]:
    """A message whose schema field is nested 1000 deep (RecursionError in the error's repr)."""
    items = [(k, msgpack.packb(v)) for k, v in {"schema": None, "schema_version": 1, **_hdr(facts, 1, "plant")}.items()]
    items[0] = ("schema", b"\x91" * 1000 + b"\x00")
    yield "plant/rooms", bytes([0x80 | len(items)]) + b"".join(msgpack.packb(k) + v for k, v in items)


def clock_stop(facts: RunFacts) -> Iterator[tuple[str, bytes]]:
    """clock/control: stop, from "coordinator" (every service exited "complete" early)."""
    yield "clock/control", encode(RunControl(**_hdr(facts, 10, "coordinator"), kind="stop", reason="done"))


def tick_overflow(facts: RunFacts) -> Iterator[tuple[str, bytes]]:
    """A valid weather/actual with tick 10**9 (the MCAP writer's time field overflowed). Packed
    by hand: today's encode refuses it."""
    body = {"schema": "thermalsim.WeatherActual", "schema_version": 1, "run_id": facts.run_id, "tick": 10**9,
            "sim_time_s": 30 * 10**9, "source": "weather", "t_out_c": -5.0}
    yield "weather/actual", msgpack.packb(body)


def flood(facts: RunFacts, n: int = 90_000) -> Iterator[tuple[str, bytes]]:
    """90 k small well-formed messages (duplicates of one weather/actual)."""
    raw = encode(WeatherActual(**_hdr(facts, 1, "weather"), t_out_c=-5.0))
    for _ in range(n):
        yield "weather/actual", raw


def huge_day_plan(facts: RunFacts) -> Iterator[tuple[str, bytes]]:
    """A valid-looking 14 MB day plan (took 10.4 s to reject)."""
    n = len(facts.room_ids)
    body = msgpack.unpackb(encode(OccupancyDayPlan(
        **_hdr(facts, 0, "occupancy"), day=0, room_ids=facts.room_ids, predicted=((0,) * 2880,) * n,
        actual_source=("x",) * n, predicted_source=("x",) * n, target_error_pct=0.0,
        achieved_error_pct=(0.0,) * n)))
    body["predicted"] = [[1] * 2880] * 4860
    yield "occupancy/day-plan", msgpack.packb(body)


ATTACKS: dict[str, Attack] = {
    "forged-control": forged_control,
    "cold-rooms": cold_rooms,
    "mixed-keys": mixed_keys,
    "deep-nesting": deep_nesting,
    "clock-stop": clock_stop,
    "tick-overflow": tick_overflow,
    "flood": flood,
    "huge-day-plan": huge_day_plan,
}


def send(rogue: RogueClient, attack: Attack, facts: RunFacts) -> int:
    """Put every message of an attack; returns how many were sent."""
    n = 0
    for suffix, payload in attack(facts):
        rogue.put(suffix, payload)
        n += 1
    return n
