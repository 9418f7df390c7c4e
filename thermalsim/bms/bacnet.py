"""The BACnet/IP edge (bacpypes3): a client application in its own asyncio thread.

``BacnetLink`` is what the adapter (services/bms), the pre-flight check and the tools use to
talk to a building's device: ``probe`` (what the device says about each mapped object, for
``thermalsim.bms.pointmap.device_problems``), ``read`` (ReadPropertyMultiple, or one
ReadProperty per point when the device refuses it), ``write`` at a point's priority,
``relinquish`` (write Null at that priority) and ``priority_slot``. Every call has a deadline
of ``(apdu_retries + 1) * apdu_timeout_s`` plus a margin, after which it raises
``DeviceUnreachable`` naming the device - the caller never hangs on a silent network.

bacpypes3 signals a BACnet error, reject or abort with ``ErrorRejectAbortNack``, a
``BaseException``: it is caught here and turned into a message naming the point.
"""
from __future__ import annotations

import asyncio
import logging
import math
import socket
import threading
import time
from typing import Any, Awaitable, Iterable, Mapping, TypeVar

from thermalsim.bms.pointmap import DeviceAnswer, DeviceSettings, Point, PointMap
from thermalsim.bms.safety import Reading

log = logging.getLogger(__name__)
T = TypeVar("T")

#: objects per ReadPropertyMultiple request: an answer of two small properties each stays inside
#: one unsegmented BACnet/IP APDU (1476 bytes); one request is one snapshot of the building
RPM_CHUNK = 40


class DeviceUnreachable(ConnectionError):
    """The device did not answer within the link's deadline (the message names it)."""


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` right now (tests and the demo pick BACnet ports this way)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def bacnet_args(address: str, instance: int, name: str) -> Any:
    """bacpypes3's argument namespace for an application at ``address`` ('host/prefix:port')."""
    from bacpypes3.argparse import SimpleArgumentParser

    return SimpleArgumentParser().parse_args(["--address", address, "--instance", str(instance), "--name", name])


def _error_text(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return text.strip()


class BacnetLink:
    """A bacpypes3 client in a background asyncio loop (see the module docstring)."""

    def __init__(self, device: DeviceSettings, *, instance: int = 4194000, name: str = "thermalsim-bms"):
        self.device = device
        self.deadline_s = (device.apdu_retries + 1) * device.apdu_timeout_s + 0.5
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="bacnet-link", daemon=True)
        self._thread.start()
        self._app: Any = None
        self._rpm_ok = device.read_multiple
        local = device.local_address
        if local.endswith(":0"):          # any free port on that interface
            host = local.split("/")[0]
            local = f"{local[:-2]}:{free_udp_port(host)}"
        self.local_address = local
        self._run(self._start(local, instance, name), 10.0, "starting the BACnet client")

    # -- plumbing ---------------------------------------------------------------------------
    def _run(self, coro: Awaitable[T], timeout_s: float, what: str) -> T:
        fut: Any = asyncio.run_coroutine_threadsafe(coro, self._loop)   # type: ignore[arg-type]
        try:
            return fut.result(timeout_s)
        except TimeoutError:
            fut.cancel()
            raise DeviceUnreachable(f"BACnet device {self.device.address} did not answer within {timeout_s:.1f} s "
                                    f"({what}; {self.device.apdu_retries + 1} tries of "
                                    f"{self.device.apdu_timeout_s:g} s)") from None

    async def _start(self, local: str, instance: int, name: str) -> None:
        from bacpypes3.app import Application

        self._app = Application.from_args(bacnet_args(local, instance, name))
        dev = self._app.device_object
        dev.apduTimeout = int(self.device.apdu_timeout_s * 1000)
        dev.numberOfApduRetries = self.device.apdu_retries

    def _addr(self) -> Any:
        from bacpypes3.pdu import Address

        return Address(self.device.address)

    def close(self) -> None:
        if self._app is not None:
            try:
                self._loop.call_soon_threadsafe(self._app.close)
            except RuntimeError:
                pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        self._app = None

    def __enter__(self) -> "BacnetLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- requests ---------------------------------------------------------------------------
    async def _rpm(self, specs: list[tuple[str, list[str]]]) -> dict[tuple[str, str], Any]:
        """ReadPropertyMultiple in chunks; returns {(object_id, property): value or BaseException}."""
        from bacpypes3.apdu import ErrorRejectAbortNack
        from bacpypes3.basetypes import ErrorType

        out: dict[tuple[str, str], Any] = {}
        for i in range(0, len(specs), RPM_CHUNK):
            flat: list[Any] = []
            for obj, props in specs[i:i + RPM_CHUNK]:
                flat += [obj, list(props)]
            try:
                result = await self._app.read_property_multiple(self._addr(), flat)
            except ErrorRejectAbortNack as exc:
                raise _Refused(_error_text(exc)) from None
            if not isinstance(result, list):
                raise _Refused(f"unexpected answer {result!r}")
            for obj_id, prop_id, _index, value in result:
                key = (f"{obj_id[0].attr},{obj_id[1]}", prop_id.attr)
                out[key] = _Failed(_error_type_text(value)) if isinstance(value, ErrorType) else value
        return out

    async def _rp(self, obj: str, prop: str) -> Any:
        from bacpypes3.apdu import ErrorRejectAbortNack
        from bacpypes3.primitivedata import ObjectIdentifier

        try:
            return await self._app.read_property(self._addr(), ObjectIdentifier(obj), prop)
        except ErrorRejectAbortNack as exc:
            return _Failed(_error_text(exc))

    async def _read_all(self, specs: list[tuple[str, list[str]]]) -> dict[tuple[str, str], Any]:
        if self._rpm_ok:
            try:
                return await self._rpm(specs)
            except _Refused as exc:
                log.warning("device %s refused ReadPropertyMultiple (%s): reading point by point",
                            self.device.address, exc)
                self._rpm_ok = False
        out: dict[tuple[str, str], Any] = {}
        for obj, props in specs:
            for prop in props:
                out[(obj, prop)] = await self._rp(obj, prop)
        return out

    def probe(self, pm: PointMap) -> dict[str, DeviceAnswer]:
        """Ask the device about every mapped object: does it exist, its units, its priority array."""
        specs = [(p.object_id, ["objectName", "units"] + (["priorityArray"] if p.commandable else []))
                 for p in pm.points]
        got = self._run(self._read_all(specs), self.deadline_s * (1 + len(specs) // RPM_CHUNK), "probing the points")
        answers: dict[str, DeviceAnswer] = {}
        for p in pm.points:
            name = got.get((p.object_id, "objectName"))
            if name is None or isinstance(name, _Failed):
                answers[p.field] = DeviceAnswer(False, error=str(name) if name is not None else "no answer")
                continue
            units = got.get((p.object_id, "units"))
            unit_text = None if units is None or isinstance(units, _Failed) else _camel_unit(units)
            pa = got.get((p.object_id, "priorityArray"))
            answers[p.field] = DeviceAnswer(True, unit_text, pa is not None and not isinstance(pa, _Failed))
        return answers

    def check_device(self) -> str:
        """Read the device object's name (the first contact): raises DeviceUnreachable if silent."""
        obj = f"device,{self.device.instance}" if self.device.instance is not None else "device,4194303"
        name = self._run(self._rp(obj, "objectName"), self.deadline_s, "reading the device object")
        if isinstance(name, _Failed):
            if "no-response" in str(name) or "timeout" in str(name).lower():
                raise DeviceUnreachable(f"BACnet device {self.device.address} did not answer "
                                        f"({self.device.apdu_retries + 1} tries of {self.device.apdu_timeout_s:g} s; "
                                        f"is it running, and is device.address right?)")
            raise DeviceUnreachable(f"BACnet device {self.device.address}: device object {obj} answered "
                                    f"{name} (is device.instance right?)")
        return str(name)

    def read(self, points: Iterable[Point]) -> dict[str, Reading]:
        """Present value (in the bus unit) and status flags of each point. When the points need
        more than one request and include a clock (``clock.sim_time_s``), the clock is read first
        and again after the last request; if it moved, everything is read again, so the values
        belong to one instant of the building."""
        pts = sorted(points, key=lambda p: p.template != "clock.sim_time_s")
        specs = [(p.object_id, [p.prop, "statusFlags"]) for p in pts]
        got = self._run(self._read_all(specs), self.deadline_s * (1 + len(specs) // RPM_CHUNK), "reading points")
        clock = pts[0] if pts and pts[0].template == "clock.sim_time_s" else None
        if clock is not None and (len(specs) > RPM_CHUNK or not self._rpm_ok):
            for _ in range(3):
                again = self._run(self._rp(clock.object_id, clock.prop), self.deadline_s, "reading the clock")
                if str(again) == str(got.get((clock.object_id, clock.prop))):
                    break
                got = self._run(self._read_all(specs), self.deadline_s * (1 + len(specs) // RPM_CHUNK),
                                "reading points")
        out: dict[str, Reading] = {}
        for p in pts:
            raw = got.get((p.object_id, p.prop))
            if raw is None or isinstance(raw, _Failed):
                out[p.field] = Reading(None, error=str(raw) if raw is not None else "no answer")
                continue
            try:
                value = p.to_bus(float(raw))
            except (TypeError, ValueError):
                out[p.field] = Reading(None, error=f"not a number: {raw!r}")
                continue
            flags = got.get((p.object_id, "statusFlags"))
            flagged = ""
            if flags is not None and not isinstance(flags, _Failed):
                bits = list(flags)
                names = [n for i, n in ((1, "fault"), (3, "out-of-service")) if len(bits) > i and bits[i]]
                flagged = ", ".join(names)
            out[p.field] = Reading(value, flagged=flagged)
        return out

    async def _write(self, point: Point, value: Any, priority: int | None) -> str:
        from bacpypes3.apdu import ErrorRejectAbortNack
        from bacpypes3.primitivedata import ObjectIdentifier

        try:
            await self._app.write_property(self._addr(), ObjectIdentifier(point.object_id), point.prop, value,
                                           priority=priority)
            return ""
        except ErrorRejectAbortNack as exc:
            return f"{point.name}: write refused: {_error_text(exc)}"

    def write(self, values: Mapping[Point, float]) -> dict[str, str]:
        """Write every (point, bus value) at its priority, concurrently; returns {field: refusal}."""
        from bacpypes3.primitivedata import Real

        pts = list(values)

        async def all_writes() -> list[str]:
            jobs = [self._write(p, Real(p.from_bus(values[p])), p.priority if p.commandable else None) for p in pts]
            return list(await asyncio.gather(*jobs))

        if not pts:
            return {}
        errors = self._run(all_writes(), self.deadline_s, "writing set points")
        return {p.field: e for p, e in zip(pts, errors) if e}

    def write_double(self, point: Point, value: float) -> list[str]:
        """A plain (non-commandable) double-precision write: the virtual building's clock."""
        from bacpypes3.primitivedata import Double

        err = self._run(self._write(point, Double(value), None), self.deadline_s, f"writing {point.field}")
        return [err] if err else []

    def relinquish(self, points: Iterable[Point]) -> list[str]:
        """Write Null at each point's priority (BACnet's relinquish); returns the refusals."""
        from bacpypes3.primitivedata import Null

        pts = [p for p in points if p.commandable]

        async def all_nulls() -> list[str]:
            return [e for e in await asyncio.gather(*(self._write(p, Null(()), p.priority) for p in pts)) if e]

        return self._run(all_nulls(), self.deadline_s, "relinquishing set points") if pts else []

    def priority_slots(self, points: Iterable[Point]) -> dict[str, float | None]:
        """The value (bus unit) each point's priority-array slot holds (None: free)."""
        pts = [p for p in points if p.commandable]
        got = self._run(self._read_all([(p.object_id, ["priorityArray"]) for p in pts]), self.deadline_s * 2,
                        "reading priority arrays")
        out: dict[str, float | None] = {}
        for p in pts:
            arr = got.get((p.object_id, "priorityArray"))
            raw = None if arr is None or isinstance(arr, _Failed) else slot_value(arr, p.priority)
            out[p.field] = None if raw is None else p.to_bus(raw)
        return out


def slot_value(priority_array: Any, priority: int) -> float | None:
    """The number at ``priority`` (1..16) of a bacpypes3 priority array, None when it is Null."""
    pv = priority_array[priority - 1]
    choice = pv._choice
    if choice is None or choice == "null":
        return None
    value = getattr(pv, choice)
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


class _Failed:
    """A per-property error in an answer (kept as text)."""

    def __init__(self, text: str):
        self.text = text

    def __str__(self) -> str:
        return self.text


class _Refused(Exception):
    """The device refused a whole ReadPropertyMultiple request."""


def _error_type_text(value: Any) -> str:
    try:
        return f"{value.errorClass.attr}: {value.errorCode.attr}"
    except AttributeError:
        return str(value)


def _camel_unit(units: Any) -> str:
    attr = getattr(units, "attr", None)
    if isinstance(attr, str):
        return attr
    return str(units)


def wait_for_device(device: DeviceSettings, timeout_s: float) -> None:
    """Poll the device object until it answers (the demo starts its virtual building first)."""
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            with BacnetLink(device) as link:
                link.check_device()
                return
        except DeviceUnreachable as exc:
            last = exc
            time.sleep(0.2)
    raise DeviceUnreachable(str(last) if last else f"BACnet device {device.address} did not come up")
