"""Workers end with the sweep: a watchdog on the parent process.

A campaign's local Dask workers are child processes of the ``thermalsim sweep`` process. If
that process is killed (even with SIGKILL, which it cannot catch), its children would live on
and keep writing. Every such worker therefore runs :func:`watch_parent` (a Dask worker
preload: ``dask_setup``): a daemon thread that polls the parent pid and ends the process as
soon as it changes (the orphan was re-parented). Polling every 0.25 s bounds the orphan's
life to well under a second, whatever the platform's parent-death signal support.
"""
from __future__ import annotations

import os
import threading
import time
from typing import Any

POLL_S = 0.25


def watch_parent(parent_pid: int | None = None, *, poll_s: float = POLL_S) -> threading.Thread:
    """Start a daemon thread that exits this process (status 3, peer lost) when its parent goes."""
    parent = os.getppid() if parent_pid is None else int(parent_pid)

    def run() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(3)     # no clean-up: the parent that would receive results is gone
            time.sleep(poll_s)

    t = threading.Thread(target=run, name="thermalsim-parent-watchdog", daemon=True)
    t.start()
    return t


def dask_setup(worker: Any) -> None:
    """Dask preload hook (``LocalCluster(preload=["thermalsim.campaign.lifeline"])``)."""
    watch_parent()
