"""In-process mode: the same cores, the same declarations and the same stepping rule, in one
thread, without a bus.

Messages are passed as objects; each is validated once, by being encoded once for the
recorder (which needs its bytes) - nothing is decoded again. Every round steps each service
as far as its inputs and the window allow (a service never runs more than ``window_ticks``
ahead of the slowest), in the services table's order; a round without progress is a deadlock
and names what each service is waiting for. The result - MCAP bytes and metrics - is
identical to a multi-process run of the same scenario (tests/test_multiprocess.py).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Callable, Iterable

from tqdm import tqdm

from thermalsim.outputs import OutputError
from thermalsim.protocols import encode
from thermalsim.protocols.codec import fused_encoder, validate
from thermalsim.runtime.core import RecorderCore
from thermalsim.runtime.declare import RUN_AHEAD_TICKS
from thermalsim.runtime.plan import Plan, build_plan
from thermalsim.runtime.stepper import Rejected, Stepper
from thermalsim.scenario import TICK_S, Scenario

log = logging.getLogger(__name__)

#: how far (ticks) any service may run ahead of the slowest one
DEFAULT_WINDOW_TICKS = RUN_AHEAD_TICKS

Observer = Callable[[str, Any], None]


class DeadlockError(RuntimeError):
    pass


def run_inprocess(sc: Scenario, out_path: str | Path, *, progress: bool = True,
                  on_tick: Callable[[int], None] | None = None, observers: Iterable[Observer] = (),
                  plan: Plan | None = None, window_ticks: int = DEFAULT_WINDOW_TICKS) -> Path:
    """Run a scenario in this process; returns the recording's path.

    ``on_tick(k)`` is called once tick k is complete (recorded); every ``observers`` callable
    gets ``(topic_suffix, message)`` for every message of the run, in publication order (use
    it to accumulate figures while the run streams).
    """
    plan = plan or build_plan(sc)
    run_id = sc.run_id
    n = sc.n_ticks
    graph = plan.graph
    # one inbox for every stepper: a message is kept once, by tick and topic, and dropped when
    # no stepper needs its tick any more (the same messages each stepper would keep itself)
    inbox: dict[int, dict[str, Any]] = {}
    steppers = [Stepper(plan.make_core(name, sc, run_id, out_path if plan.spec(name).records_all else None),
                        plan.spec(name), n, TICK_S, inbox=inbox) for name in plan.names]
    recorders = [st for st in steppers if st.records_all]
    if not recorders:
        for st in steppers:
            st.finish("aborted", "no recorder")
        raise ValueError(f"{plan.table_path}: the services table has no recorder (a row whose core declares "
                         f"records_all, like the logger); a run must be recorded")
    watchers = tuple(observers)
    # per topic: whether it is recorded (then encoded, which validates it, else validated), the
    # recorders that keep its bytes, and whether a stepper reads it as a declared input (then it
    # goes to the inbox, once per tick: a second one is refused as a stepper's offer refuses it),
    # the declared class and its generated encoder (``encode`` for anything else or in doubt)
    delivery: dict[str, tuple[bool, tuple[Stepper, ...], bool, type, Callable[[Any], bytes | None]]] = {}
    for topic, output in graph.outputs.items():
        recs = tuple(st for st in recorders if output.recorded and st.name != graph.owners[topic])
        reads = tuple(st for st in steppers if not st.records_all and topic in st.spec.subscriptions())
        scheduled_for = tuple(st for st in recs if any(i.topic == topic for i in st.spec.inputs))
        delivery[topic] = (output.recorded, recs, bool(reads or scheduled_for), output.message,
                           fused_encoder(output.message) if output.recorded else encode)
    keep = max(st.spec.max_lag_ticks for st in steppers)
    dropped = 0                                   # inbox ticks below this are gone

    pace = recorders[0]
    status, reason = "complete", ""
    bar = tqdm(total=n, desc=f"{sc.name} (in-process)", unit="tick", disable=not progress, mininterval=0.5)
    reported = 0
    try:
        grant = min(window_ticks, n)
        while True:
            progressed = False
            low = n
            for st in steppers:
                # every stepper, every round: the grant moves on each round a tick completes, so
                # skipping those with nothing new would save a call only in the rare others
                if st.next_tick < n:                  # not st.done (every stepper runs n ticks)
                    tick_before, released_before = st.next_tick, st.released
                    for topic, msg in st.advance(grant):
                        # route: validate once (by encoding, where a recorder needs the bytes), keep
                        # it once for every reader, hand its bytes to the recorders, then the observers
                        recorded, recs, stored, declared, fused = delivery[topic]
                        tick = msg.tick
                        bucket: dict[str, Any] | None = None
                        if stored:
                            bucket = inbox.get(tick)
                            if bucket is None:
                                bucket = inbox[tick] = {}
                            elif topic in bucket:
                                raise Rejected(f"duplicate message on '{topic}' for tick {tick} "
                                               f"(the first one is kept)")
                        if recorded:
                            raw = fused(msg) if type(msg) is declared else None
                            if raw is None:
                                raw = encode(msg)
                            for rec in recs:
                                if tick >= rec.next_tick:
                                    records = rec.records.get(tick)
                                    if records is None:
                                        records = rec.records[tick] = []
                                    records.append((topic, type(msg), raw, msg.sim_time_s))
                                else:                # an event after its tick was written: the stepper's rule
                                    rec.offer(topic, msg, raw)
                        else:
                            validate(msg)
                        if bucket is not None:
                            bucket[topic] = msg
                        for watch in watchers:
                            watch(topic, msg)
                    if not progressed and (st.next_tick != tick_before or st.released != released_before):
                        progressed = True
                if st.next_tick < low:
                    low = st.next_tick
            while dropped < low - keep:
                inbox.pop(dropped, None)
                dropped += 1
            done_through = pace.next_tick
            if done_through > reported:
                if on_tick:
                    for k in range(reported, done_through):
                        on_tick(k)
                bar.update(done_through - reported)
                reported = done_through
            if low >= n:
                break
            new_grant = min(low + window_ticks, n)
            if not progressed and new_grant == grant:
                waits = {st.name: st.missing() for st in steppers if not st.done}
                raise DeadlockError(f"tick {low}: no service can step; waiting: {waits}")
            grant = new_grant
        bar.close()
    except BaseException as exc:
        status, reason = "aborted", f"{type(exc).__name__}: {exc}"
        raise
    finally:
        for st in steppers:
            try:
                st.finish(status, reason)
            except OutputError as exc:        # disk full: one line naming the file, no traceback
                log.error("%s: while finishing: %s", st.name, exc)
                if status == "complete":
                    raise
            except Exception:
                log.exception("%s: error while finishing", st.name)
                if status == "complete":
                    raise
    path = next((st.core.result_path for st in recorders if isinstance(st.core, RecorderCore)), None)
    if path is None:
        raise RuntimeError(f"the recorder {recorders[0].name!r} reported no recording")
    log.info("recording %s (%s)", path, status)
    return path
