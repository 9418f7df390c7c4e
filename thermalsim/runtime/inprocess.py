"""In-process mode: the same cores and the same encoded messages, in one thread.

Each published message is encoded once and decoded by every subscriber, exactly as over
Zenoh; a tick proceeds by stepping every core whose required inputs are present, in a fixed
order, until all have stepped (a round without progress is a deadlock and names what each
core is waiting for). The result - MCAP bytes and metrics - is identical to a multi-process
run of the same scenario (tests/test_modes_identical.py).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Callable, Sequence

from tqdm import tqdm

from thermalsim.protocols import ServiceDone, Tick, decode, encode, topic_type
from thermalsim.runtime.core import ServiceCore, suffix_matches
from thermalsim.runtime.plan import COORDINATOR, make_core, service_names
from thermalsim.scenario import TICK_S, Scenario

log = logging.getLogger(__name__)


class DeadlockError(RuntimeError):
    pass


def run_inprocess(sc: Scenario, out_path: str | Path, *, progress: bool = True,
                  on_tick: Callable[[int], None] | None = None,
                  observers: Sequence[Callable[[str, Any], None]] = ()) -> Path:
    """Run a scenario in this process and record it to ``out_path`` (MCAP).

    ``observers`` are called as ``observer(topic_suffix, decoded_msg)`` for every routed
    message, in routing order, with the logger's decoded copy (what the recording holds) - e.g. a
    streaming KPI accumulator, so KPIs need no read-back of the recording.
    """
    run_id = sc.run_id
    names = service_names(sc)
    cores: dict[str, ServiceCore] = {n: make_core(n, sc, run_id, out_path) for n in names}
    logger = cores["logger"]
    others = [n for n in names if n != "logger"]

    subscribers: dict[str, list[str]] = {}

    def route(suffix: str, msg: Any) -> None:
        raw = encode(msg)
        cls = topic_type(suffix)
        names_for = subscribers.get(suffix)
        if names_for is None:
            names_for = subscribers[suffix] = [
                n for n, core in cores.items() if any(suffix_matches(p, suffix) for p in core.subscriptions)]
        recorded = None
        for n in names_for:
            m = decode(raw, cls)        # every subscriber decodes its own copy, as over Zenoh
            if n == "logger":
                logger.accept_raw(suffix, m, raw)  # type: ignore[attr-defined]
                recorded = m
            else:
                cores[n].accept(suffix, m)
        if observers:                   # the logger's copy: exactly what the recording holds
            seen = recorded if recorded is not None else decode(raw, cls)
            for observer in observers:
                observer(suffix, seen)

    status, reason = "complete", ""
    try:
        bar = tqdm(total=sc.n_ticks, desc=f"{sc.name} (in-process)", unit="tick", disable=not progress,
                   mininterval=0.5)
        for k in range(sc.n_ticks):
            route("clock/tick", Tick(run_id=run_id, tick=k, sim_time_s=k * TICK_S, source=COORDINATOR,
                                     n_ticks=sc.n_ticks))
            published = {n: 0 for n in others}
            for n in others:
                outs = cores[n].release(k)
                published[n] += len(outs)
                for suffix, msg in outs:
                    route(suffix, msg)
            pending = list(others)
            while pending:
                progressed = False
                for n in list(pending):
                    core = cores[n]
                    if core.ready(k):
                        outs = core.step(k)
                        published[n] += len(outs)
                        for suffix, msg in outs:
                            route(suffix, msg)
                        route(f"svc/{n}/done", ServiceDone(run_id=run_id, tick=k, sim_time_s=k * TICK_S, source=n,
                                                           n_published=published[n]))
                        core.after_tick(k)
                        pending.remove(n)
                        progressed = True
                if not progressed:
                    waits = {n: cores[n].inbox.missing(cores[n].required(k), k) for n in pending}
                    raise DeadlockError(f"tick {k}: no service can step; waiting: {waits}")
            if not logger.ready(k):
                raise DeadlockError(f"tick {k}: logger incomplete: {logger.waiting_for(k)}")  # type: ignore[attr-defined]
            logger.step(k)
            if on_tick:
                on_tick(k)
            bar.update(1)
        bar.close()
    except BaseException as exc:
        status, reason = "aborted", f"{type(exc).__name__}: {exc}"
        raise
    finally:
        for n in others:
            cores[n].finish()
        path = logger.finish_recording(status, reason)  # type: ignore[attr-defined]
        log.info("recording %s (%s)", path, status)
    return path
