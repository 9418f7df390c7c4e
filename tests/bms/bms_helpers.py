"""Helpers of the BMS tests: scenarios against a virtual building on a free port, the simulated
twin, and an independent BACnet client (BAC0, not the adapter's code) polling the building."""
from __future__ import annotations

import asyncio
import re
import threading
import time
from pathlib import Path
from typing import Any, Callable

from thermalsim.bms.compare import simulated_twin
from thermalsim.bms.pointmap import bundled_point_map_path

POINT_MAP = bundled_point_map_path("virtual-5-rooms")

SCENARIO = """
[run]
name = "{name}"
start_date = 2016-01-15
days = 1
duration_h = {hours}
seed = 42
season = "winter"

[plant]
command_delay_ticks = {delay}

[weather]
source = "kitchener-waterloo-2016-01"

[occupancy]
{occupancy}
error_pct = 0.0

[controller]
kind = "{controller}"

[spot]
enabled = true

[services]
table = "bms"

[pacing]
mode = "wall-clock"
speed = {speed}

[bms]
point_map = "map.toml"
"""


def point_map_text(*, drop: tuple[str, ...] = (), edits: dict[str, str] | None = None,
                   header: dict[str, str] | None = None) -> str:
    """The bundled map, without the [[points]] whose field matches a ``drop`` regex, with text edits."""
    text = POINT_MAP.read_text()
    for pattern in drop:
        text = re.sub(r'\[\[points\]\]\nfield = "' + pattern + r'"\n[^\[]*', "", text)
    for old, new in (edits or {}).items():
        assert old in text, old
        text = text.replace(old, new, 1)
    for old, new in (header or {}).items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def night_occupancy_csv(path: Path) -> Path:
    """Five desks occupied from about 01:00 to 03:00 on five weekdays (a short test sees occupants)."""
    import datetime as dt

    rows = ["timestamp,space_id,occupied"]
    days = [dt.date(2016, 1, 11) + dt.timedelta(d) for d in range(5)]
    for s in range(5):
        for d in days:
            for minute in range(0, 1440, 15):
                t = dt.datetime.combine(d, dt.time(minute // 60, minute % 60))
                occ = 1 if 60 + 15 * s <= minute < 180 + 10 * ((s + d.day) % 3) else 0
                rows.append(f"{t:%Y-%m-%d %H:%M},desk-{s + 1},{occ}")
    path.write_text("\n".join(rows) + "\n")
    return path


def write_scenario(folder: Path, name: str, *, controller: str = "schedule-original", hours: float = 1.0,
                   delay: int = 1, speed: float = 300.0, map_text: str | None = None,
                   night_occupants: bool = False) -> tuple[Path, Path]:
    """A building scenario and its simulated twin in ``folder``; returns (building, simulated) paths."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "map.toml").write_text(map_text if map_text is not None else POINT_MAP.read_text())
    occupancy = 'source = "bundled"'
    if night_occupants:
        night_occupancy_csv(folder / "night.csv")
        occupancy = 'source = "night.csv"\npool = "real"'
    text = SCENARIO.format(name=name, hours=hours, delay=delay, controller=controller, speed=speed,
                           occupancy=occupancy)
    bms, sim = folder / f"{name}.toml", folder / f"{name}-sim.toml"
    bms.write_text(text)
    sim.write_text(simulated_twin(text))
    return bms, sim


def slot(pv: Any) -> float | None:
    """A BACnet PriorityValue as a number (None: Null)."""
    choice = pv._choice
    return None if choice in (None, "null") else float(getattr(pv, choice))


class Watcher:
    """An independent BACnet client (BAC0) in its own thread: polls the priority arrays and present
    values of some objects every ``period_s``; ``samples`` collects (wall time, {object: (slots, pv)})."""

    def __init__(self, address: str, objects: list[str], period_s: float = 0.05):
        self.address, self.objects, self.period_s = address, objects, period_s
        self.samples: list[tuple[float, dict[str, tuple[list[float | None], float]]]] = []
        self.errors: list[str] = []
        self.actions: list[tuple[str, Callable[[Any], Any]]] = []   # one-off coroutine factories to run
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    def __enter__(self) -> "Watcher":
        self._thread.start()
        assert self._ready.wait(30), "BAC0 did not start"
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(20)

    async def _main(self) -> None:
        import BAC0

        from thermalsim.bms.bacnet import free_udp_port

        async with BAC0.start(ip=f"127.0.0.1/8:{free_udp_port()}") as bacnet:
            self.bacnet = bacnet
            self._ready.set()
            while not self._stop.is_set():
                while self.actions:
                    name, make = self.actions.pop(0)
                    try:
                        await make(bacnet)
                    except BaseException as exc:         # bacpypes3 errors are BaseExceptions
                        self.errors.append(f"{name}: {exc!r}")
                snap: dict[str, tuple[list[float | None], float]] = {}
                for obj in self.objects:
                    try:
                        arr = await bacnet.read(f"{self.address} {obj} priorityArray")
                        pv = await bacnet.read(f"{self.address} {obj} presentValue")
                        snap[obj] = ([slot(x) for x in arr], float(pv))
                    except BaseException as exc:
                        self.errors.append(f"{obj}: {exc!r}")
                self.samples.append((time.monotonic(), snap))
                await asyncio.sleep(self.period_s)

    def read_now(self, what: str, timeout_s: float = 10.0) -> Any:
        """Read one property ('analogInput 50 presentValue') from the watcher's thread."""
        box: dict[str, Any] = {}
        done = threading.Event()

        async def job(bacnet: Any) -> None:
            try:
                box["v"] = await bacnet.read(f"{self.address} {what}")
            finally:
                done.set()

        self.actions.append((what, job))
        assert done.wait(timeout_s), f"no answer for {what}"
        return box.get("v")

    def write_now(self, what: str, value: Any, timeout_s: float = 10.0) -> None:
        """Write ('analogInput 2 outOfService', True) from the watcher's thread."""
        done = threading.Event()

        async def job(bacnet: Any) -> None:
            try:
                await bacnet._write(f"{self.address} {what} {value}")
            finally:
                done.set()

        self.actions.append((what, job))
        assert done.wait(timeout_s), f"write {what} did not finish"
