"""The one-command demo: ``thermalsim run`` of a scenario with ``[bms] virtual_building = true``
starts ``thermalsim virtual-building`` as its own process on a free loopback UDP port, points
every service at it (``THERMALSIM_BMS_ADDRESS``), and stops it when the run ends."""
from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import sys
from pathlib import Path
from typing import Iterator

from thermalsim.bms.bacnet import free_udp_port, wait_for_device
from thermalsim.bms.pointmap import DeviceSettings, load_point_map
from thermalsim.scenario import Scenario

log = logging.getLogger(__name__)
ADDRESS_ENV = "THERMALSIM_BMS_ADDRESS"     # thermalsim.services.bms.core.ADDRESS_ENV


@contextlib.contextmanager
def virtual_building_process(sc: Scenario, out_dir: Path, *, start_timeout_s: float = 60.0) -> Iterator[str]:
    """Run a virtual building for the length of the block; yields its address ('host:port')."""
    assert sc.bms_point_map is not None
    pm = load_point_map(sc.bms_point_map, sc.building)
    port = free_udp_port()
    address = f"127.0.0.1:{port}"
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / f"{sc.run_id}.virtual-building.log"
    with open(log_path, "w") as log_fh:
        proc = subprocess.Popen([sys.executable, "-m", "thermalsim", "--log-level", "INFO", "virtual-building",
                                 str(sc.path), "--port", str(port)], stdin=subprocess.DEVNULL, stdout=log_fh,
                                stderr=log_fh)
    old = os.environ.get(ADDRESS_ENV)
    os.environ[ADDRESS_ENV] = address
    try:
        dev = pm.device
        wait_for_device(DeviceSettings(address, dev.instance, dev.priority, dev.local_address, dev.apdu_timeout_s,
                                       dev.apdu_retries, dev.read_multiple), start_timeout_s)
        log.info("virtual building (pid %d) answers on %s; its log: %s", proc.pid, address, log_path)
        print(f"virtual BACnet building on {address} (pid {proc.pid}, {sc.pacing_speed:g} x real time); "
              f"log {log_path}", flush=True)
        yield address
    finally:
        if old is None:
            os.environ.pop(ADDRESS_ENV, None)
        else:
            os.environ[ADDRESS_ENV] = old
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
