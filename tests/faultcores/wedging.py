"""Test-only service cores for the fault tests (tests/test_faults_runtime.py): real cores
that misbehave at a chosen tick, run as real service processes (the test puts this folder on
the services' PYTHONPATH and names the core in its services table).

``WedgingPlant`` is the plant until tick ``options.wedge_at_tick``; there its step never
returns - the main loop of the process is wedged while its Zenoh session (Rust threads: the
link, its keep-alive and the liveliness token) stays alive, the case the progress deadline
exists for. It logs the wall-clock moment it wedges so the test can time the verdict.
"""
from __future__ import annotations

import logging
import threading
import time
from typing import Any

from thermalsim.runtime.core import TickInputs
from thermalsim.services.plant.core import PlantCore

log = logging.getLogger("thermalsim.faultcores")


class WedgingPlant(PlantCore):
    def step(self, tick: int, inputs: TickInputs) -> list[Any]:
        at = int((self.ctx.options or {}).get("wedge_at_tick", 50))
        if tick == at:
            log.warning("WEDGED at tick %d at %.3f (wall clock)", tick, time.time())
            threading.Event().wait()          # never set: a hang, not a crash
        return super().step(tick, inputs)
