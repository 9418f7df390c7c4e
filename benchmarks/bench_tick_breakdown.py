"""Where the CPU of an in-process day goes: per part, per tick.

Runs a scenario in-process (warm: one untimed run first), with the parts of the loop wrapped
in CPU-time counters (``time.process_time``): every core's ``release`` and ``step`` (by
class), the codec's encode (validation + msgpack), the MCAP writer (within the logger's step)
and, with ``--kpis``, the streaming KPI observer. What is left is the runtime itself (the
stepper and the in-process driver). The wrappers add about a microsecond per call, so the
parts sum to a little more than an unwrapped run; the total is printed beside it.

    python benchmarks/bench_tick_breakdown.py [--scenario winter-day] [--repeat 3] [--kpis]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable


def _counted(fn: Callable[..., Any], key: str, acc: dict[str, float], stack: list[str],
             calls: dict[str, int] | None = None) -> Callable[..., Any]:
    """``fn`` with its exclusive CPU time added to ``acc[key]`` (time in nested counted calls
    goes to their own keys) and its calls counted in ``calls[key]``."""
    clock = time.process_time
    counts: dict[str, int] = calls if calls is not None else defaultdict(int)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        counts[key] += 1
        t0 = clock()
        stack.append(key)
        try:
            return fn(*args, **kwargs)
        finally:
            stack.pop()
            dt = clock() - t0
            acc[key] += dt
            if stack:
                acc[stack[-1]] -= dt
    return wrapper


def _wrapper_cost_s(n: int = 20000) -> float:
    """CPU [s] one counted call adds, from calling a counted and a plain no-op ``n`` times."""
    def noop() -> None:
        return None
    counted = _counted(noop, "noop", defaultdict(float), [])
    best = []
    for fn in (noop, counted):
        runs = []
        for _ in range(5):
            c0 = time.process_time()
            for _ in range(n):
                fn()
            runs.append(time.process_time() - c0)
        best.append(min(runs))
    return max(best[1] - best[0], 0.0) / n


def main() -> None:
    import thermalsim.runtime.inprocess as inproc
    from thermalsim.campaign.runner import streaming_kpis_for
    from thermalsim.recording.writer import McapRecorder
    from thermalsim.runtime.plan import build_plan
    from thermalsim.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="winter-day")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kpis", action="store_true", help="also run the streaming KPI observer")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    plan = build_plan(sc)
    classes = {plan.row(n).core_class() for n in plan.names}

    def run(out: Path) -> None:
        obs = [streaming_kpis_for(sc)] if args.kpis else []
        inproc.run_inprocess(sc, out, progress=False, observers=obs)
        for o in obs:
            o.finish()

    with tempfile.TemporaryDirectory() as tmp:
        run(Path(tmp) / "warm.mcap")
        totals = []
        for i in range(args.repeat):
            c0 = time.process_time()
            run(Path(tmp) / f"plain-{i}.mcap")
            totals.append(time.process_time() - c0)
        acc: dict[str, float] = defaultdict(float)
        calls: dict[str, int] = defaultdict(int)
        stack: list[str] = []
        saved: list[tuple[Any, str, Any]] = []

        def wrap(owner: Any, attr: str, key: str) -> None:
            saved.append((owner, attr, owner.__dict__[attr]))
            setattr(owner, attr, _counted(owner.__dict__[attr], key, acc, stack, calls))

        for cls in sorted(classes, key=lambda c: c.__name__):
            for attr in ("release", "step"):
                if attr in cls.__dict__:
                    wrap(cls, attr, f"{cls.__name__}.{attr}")
        from thermalsim.runtime.plan import Plan
        wrap(Plan, "make_core", "build cores (start-up)")
        wrap(McapRecorder, "write_many", "MCAP write (records)")
        wrap(McapRecorder, "tick_done", "MCAP chunk flush (zstd)")
        saved.append((inproc, "encode", inproc.encode))
        inproc.encode = _counted(inproc.encode, "encode (validate + msgpack)", acc, stack,  # type: ignore[attr-defined]
                                 calls)
        if args.kpis:
            from thermalsim.metrics.stream import StreamingKpis
            wrap(StreamingKpis, "__call__", "streaming KPIs")
        wrapped_total = []
        for i in range(args.repeat):
            c0 = time.process_time()
            run(Path(tmp) / f"wrapped-{i}.mcap")
            wrapped_total.append(time.process_time() - c0)
        for owner, attr, fn in saved:
            setattr(owner, attr, fn)
    n = sc.n_ticks * args.repeat
    total = sum(wrapped_total)
    overhead_us = 1e6 * _wrapper_cost_s()
    print(f"{args.scenario}: {sc.n_ticks} ticks; CPU of a run (cores built, loop, finish): median "
          f"{statistics.median(totals):.3f} s unwrapped, {statistics.median(wrapped_total):.3f} s wrapped "
          f"(repeat {args.repeat})")
    print(f"each counted call adds about {overhead_us:.2f} us of CPU (two clock reads and the bookkeeping; "
          f"measured now): a part with many calls per tick reads high by about calls x that")
    print(f"{'part':<34} {'us/tick':>8} {'share':>6} {'calls/tick':>10}")
    parts = sorted(acc.items(), key=lambda kv: -kv[1])
    for key, v in parts:
        print(f"{key:<34} {1e6 * v / n:8.1f} {100 * v / total:5.1f}% {calls[key] / n:10.2f}")
    rest = total - sum(acc.values())
    print(f"{'runtime (stepper, driver), rest':<34} {1e6 * rest / n:8.1f} {100 * rest / total:5.1f}%")
    loop = total - acc["build cores (start-up)"]
    print(f"loop CPU (all but building the cores): {loop / args.repeat:.3f} s per run, {1e6 * loop / n:.1f} us/tick")


if __name__ == "__main__":
    main()
