"""The bus: a thin wrapper over a Zenoh session delivering everything into one queue, or -
once a handler is set (``deliver_to``) - straight to that handler from Zenoh's callback
thread (no hand-off to another thread: the fast path for services whose steps are short).
Facts designed around (measured with zenoh 1.10, docs/bus-performance.md): publish with
CongestionControl.BLOCK (the default DROP can lose messages under load); the coordinator
runs a router-mode session on a loopback port and every service is a client of it, with
multicast scouting off (peers on a hub do not hear each other without gossip; and a peer link
between services would bypass the router's access control, docs/security.md); a session is
always closed (``with``) so exit never hangs; processes are spawned, never forked after
``zenoh.open``; publications are gated on liveliness (a publisher's first messages are lost
if sent before the subscriber's declaration has arrived).

Never a blocking put in Zenoh's callback thread: with direct delivery, ``publish`` hands the
message to one sender thread (``send_from_thread``). A put with CongestionControl.BLOCK
waits while the router's queue towards this session is full; if the thread waiting is the
one that reads this session's link, the router's queue never drains - a deadlock that a flood
of 90 k messages made happen (the router's forwarding blocks on a full queue towards a
client whose reader is itself blocked in a put). The sender thread keeps the order of puts.
"""
from __future__ import annotations

import logging
import queue
import socket
import threading
from dataclasses import dataclass
from typing import Any, Callable, Mapping

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BusEvent:
    kind: str            # "msg" | "alive" | "dead"
    key: str
    payload: bytes = b""


def free_tcp_port() -> int:
    """A free TCP port on 127.0.0.1 (for the coordinator's router)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class SessionRefused(ConnectionError):
    """Zenoh would not open the session: the router refused it (credentials, certificate) or
    is unreachable."""


class ZenohBus:
    """One Zenoh session; all subscriptions and liveliness changes go to one FIFO queue.

    ``config``: a configuration dictionary from thermalsim.runtime.access (the run's
    authenticated router, or a client of it authenticated as its service)."""

    def __init__(self, config: Mapping[str, Any]):
        import zenoh

        from thermalsim.runtime.security import to_zenoh

        self._zenoh = zenoh
        self._queue: "queue.SimpleQueue[BusEvent]" = queue.SimpleQueue()   # C-level: cheap hand-off
        try:
            self._session = zenoh.open(to_zenoh(config))
        except zenoh.ZError as exc:
            raise SessionRefused(str(exc).splitlines()[0][:300]) from None
        self._subs: list[Any] = []
        self._pubs: dict[str, Any] = {}
        self._tokens: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False
        self._handler: Callable[[BusEvent], None] | None = None
        self._outbox: "queue.SimpleQueue[tuple[Any, bytes] | None] | None" = None
        self._sender: threading.Thread | None = None
        self._send_error: BaseException | None = None

    # -- receiving ---------------------------------------------------------------------------
    def deliver_to(self, handler: Callable[[BusEvent], None] | None) -> None:
        """From now on, call ``handler(event)`` in Zenoh's callback thread instead of queueing
        (the handler serialises itself). Events queued before stay in the queue: drain them."""
        self._handler = handler

    def _deliver(self, ev: BusEvent) -> None:
        handler = self._handler
        if handler is None:
            self._queue.put(ev)
        else:
            handler(ev)

    def subscribe(self, key_expr: str) -> None:
        def on_sample(sample: Any) -> None:
            self._deliver(BusEvent("msg", str(sample.key_expr), sample.payload.to_bytes()))

        self._subs.append(self._session.declare_subscriber(key_expr, on_sample))

    def watch_liveliness(self, key_expr: str) -> None:
        """Report tokens matching key_expr as 'alive' (also those already present) and 'dead'."""
        z = self._zenoh

        def on_token(sample: Any) -> None:
            kind = "alive" if sample.kind == z.SampleKind.PUT else "dead"
            self._deliver(BusEvent(kind, str(sample.key_expr)))

        self._subs.append(self._session.liveliness().declare_subscriber(key_expr, on_token, history=True))

    def recv(self, timeout_s: float | None) -> BusEvent | None:
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    # -- sending -----------------------------------------------------------------------------
    def declare_alive(self, key: str) -> None:
        self._tokens.append(self._session.liveliness().declare_token(key))

    def declare_publisher(self, key: str) -> Any:
        """Declare (once) a reliable, blocking publisher on ``key``."""
        z = self._zenoh
        with self._lock:
            pub = self._pubs.get(key)
            if pub is None:
                pub = self._session.declare_publisher(
                    key, congestion_control=z.CongestionControl.BLOCK, reliability=z.Reliability.RELIABLE
                )
                self._pubs[key] = pub
        return pub

    def publish(self, key: str, payload: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self.declare_publisher(key)
        outbox = self._outbox
        if outbox is None:
            pub.put(payload)
            return
        if self._send_error is not None:
            raise ConnectionError(f"the sender thread failed: {self._send_error}")
        outbox.put((pub, payload))

    def send_from_thread(self) -> None:
        """From now on every ``publish`` is put by one sender thread, in order (call before
        publishing from Zenoh's callback thread; see the module docstring)."""
        if self._outbox is not None:
            return
        outbox: "queue.SimpleQueue[tuple[Any, bytes] | None]" = queue.SimpleQueue()

        def send() -> None:
            while (item := outbox.get()) is not None:
                try:
                    item[0].put(item[1])
                except BaseException as exc:  # noqa: BLE001 - reported by the next publish
                    self._send_error = exc
                    return

        self._outbox = outbox
        self._sender = threading.Thread(target=send, name="zenoh-sender", daemon=True)
        self._sender.start()

    def flush(self, timeout_s: float = 10.0) -> bool:
        """Wait until every message handed to the sender thread is put (and stop it); True
        if they all were. Later publishes are put directly."""
        outbox, sender = self._outbox, self._sender
        if outbox is None or sender is None:
            return True
        self._outbox = None
        outbox.put(None)
        sender.join(timeout_s)
        self._sender = None
        return not sender.is_alive() and self._send_error is None

    def close(self) -> None:
        if self._closed:
            return
        if not self.flush():
            log.warning("messages still unsent when the session closed")
        self._closed = True
        for obj in [*self._tokens, *self._subs, *self._pubs.values()]:
            try:
                obj.undeclare()
            except Exception:  # pragma: no cover - best effort on shutdown
                pass
        try:
            self._session.close()
        except Exception:  # pragma: no cover
            pass

    def __enter__(self) -> "ZenohBus":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
